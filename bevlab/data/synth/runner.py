"""``generate``: write the synthetic world to a folder, in parallel, resumable, with a progress bar.

The folder's identity (format, resolved parameters, seed, version, generator version) is kept in
``<out>/bevlab_synth.json``. A rerun with the same arguments skips finished scenes (each scene is written
file by file with temporary files + rename, then marked done in ``<out>/.bevlab_synth/``); a non-empty folder
made with other arguments, or holding something else, is refused with an error naming it. The tables
(nuScenes) or the split folders (Argoverse 2) are complete only once every scene is.
"""

from __future__ import annotations

import json
import multiprocessing as mp
from pathlib import Path
from typing import Any, Literal

from bevlab.data.locking import locked_output
from bevlab.data.synth.io import write_json
from bevlab.data.synth.presets import SynthParams, resolve_params
from bevlab.data.synth.world import World
from bevlab.errors import BEVLabError
from bevlab.io import remove_stale_temp_files

GENERATOR_VERSION = "2"
"""Bumped whenever the same arguments would produce different files (2: scene-disjoint train / val / test
splits)."""
MANIFEST = "bevlab_synth.json"
STATE = ".bevlab_synth"
FORMATS = ("nuscenes", "av2")


class SynthError(BEVLabError):
    """Bad arguments or an output folder that cannot be used."""


def _identity(fmt: str, params: SynthParams, seed: int, version: str) -> dict[str, Any]:
    return {
        "generator": "bevlab.data.synth",
        "generator_version": GENERATOR_VERSION,
        "format": fmt,
        "seed": int(seed),
        "version": version,
        "params": params.to_dict(),
    }


def _check_folder(out: Path, identity: dict[str, Any]) -> dict[str, Any] | None:
    """The manifest of a resumable run, None for an empty/new folder; raises for anything else."""
    if not out.exists():
        return None
    if not out.is_dir():
        raise SynthError(f"synth: --out {out} exists and is not a folder")
    manifest_path = out / MANIFEST
    if not manifest_path.exists():
        if any(out.iterdir()):
            raise SynthError(
                f"synth: --out {out} is not empty and was not written by 'bevlab synth'; "
                f"choose an empty or new folder"
            )
        return None
    try:
        manifest = json.loads(manifest_path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise SynthError(f"synth: cannot read {manifest_path}: {e}") from e
    theirs = {k: manifest.get(k) for k in identity}
    if theirs != identity:
        diff = [k for k in identity if theirs.get(k) != identity[k]]
        if "params" in diff:
            diff.remove("params")
            diff += [
                f"params.{k}"
                for k in identity["params"]
                if (theirs.get("params") or {}).get(k) != identity["params"][k]
            ]
        shown = ", ".join(f"{k} (there: {_lookup(theirs, k)!r}, now: {_lookup(identity, k)!r})" for k in diff)
        raise SynthError(
            f"synth: --out {out} holds a synthetic dataset made with other arguments: {shown}; "
            f"use the same arguments to resume it, or another folder"
        )
    return manifest


def _lookup(d: dict, dotted: str):
    for part in dotted.split("."):
        d = (d or {}).get(part)
    return d


_WORLD: World | None = None


def _use_world(world: World) -> None:
    global _WORLD
    _WORLD = world


def _init_worker(params: SynthParams, seed: int) -> None:
    _use_world(World(params, seed))


def _run_scene(args: tuple[str, int, str]) -> tuple[int, Any]:
    fmt, index, out = args
    world = _WORLD
    assert world is not None
    root = Path(out)
    state = root / STATE / f"{world.scenes[index].name}.json"
    if state.exists():
        return index, json.loads(state.read_text())
    if fmt == "nuscenes":
        from bevlab.data.synth.nuscenes_writer import write_scene
    else:
        from bevlab.data.synth.av2_writer import write_scene
    try:
        result = write_scene(world, index, root)
    except BEVLabError:  # already names the file and what to do
        raise
    except Exception as e:  # name the scene; keep the cause
        raise RuntimeError(f"synth: scene {world.scenes[index].name} failed: {e}") from e
    write_json(state, result, indent=None)
    return index, result


@locked_output("out", "bevlab synth")
def generate(
    out: str | Path,
    fmt: Literal["nuscenes", "av2"] = "nuscenes",
    preset: str = "small",
    *,
    scenes: int | None = None,
    samples_per_scene: int | None = None,
    image_size: tuple[int, int] | None = None,
    seed: int = 0,
    version: str = "v1.0-synth",
    workers: int = 1,
    progress: bool = True,
) -> Path:
    """Write the synthetic world and return the dataroot (``out``).

    Args:
        out: output folder (created; must be empty, new, or a previous run with the same arguments).
        fmt: ``"nuscenes"`` (a nuScenes dataroot with ``<version>/``) or ``"av2"`` (``train/``, ``val/``,
            ``test/``).
        preset: ``tiny``, ``small`` or ``benchmark`` (see ``bevlab.data.synth.presets``).
        scenes: number of scenes, overriding the preset's.
        samples_per_scene: 2 Hz keyframes per scene (av2 writes the 10 Hz sweeps), overriding the preset's.
        image_size: ``(H, W)`` in pixels of the camera of the chosen format, overriding the preset's.
        seed: the world's seed; the same seed gives the same world in both formats and identical files.
        version: nuScenes table folder name (ignored for av2).
        workers: processes rendering scenes in parallel (the output does not depend on it).
        progress: show a rich progress bar.

    Raises:
        SynthError: an unknown format or preset; an invalid override, ``workers`` or ``version``; an ``out``
            that holds something else or was written with other arguments.
        WriteError: ``out`` is not a folder or cannot be created, or another process is writing into it.
        RuntimeError: writing a scene failed (the message names the scene; the cause is chained).
    """
    if fmt not in FORMATS:
        raise SynthError(f"synth: unknown format {fmt!r}; choose one of {', '.join(FORMATS)}")
    try:
        params = resolve_params(
            preset, scenes=scenes, samples_per_scene=samples_per_scene, image_size=image_size
        )
    except ValueError as e:
        raise SynthError(str(e)) from e
    if workers < 1:
        raise SynthError(f"synth: --workers must be >= 1, got {workers}")
    if fmt == "nuscenes" and (not version or "/" in version or version.startswith(".")):
        raise SynthError(f"synth: invalid --version {version!r} (a folder name such as v1.0-synth)")
    out = Path(out)
    identity = _identity(fmt, params, seed, version if fmt == "nuscenes" else "")
    manifest = _check_folder(out, identity)
    if manifest is not None and manifest.get("complete"):
        return out
    out.mkdir(parents=True, exist_ok=True)
    remove_stale_temp_files(out)  # a killed run's half-written files
    write_json(
        out / MANIFEST,
        {**identity, "preset": preset if isinstance(preset, str) else None, "complete": False},
        indent=2,
    )

    world = World(params, seed)
    if fmt == "nuscenes":
        from bevlab.data.synth.nuscenes_writer import write_maps

        write_maps(world, out)
    order = sorted(range(params.scenes), key=lambda i: (world.scenes[i].location, i))
    frames = params.samples_per_scene if fmt == "nuscenes" else params.steps_per_scene
    results: dict[int, Any] = {}
    tasks = [(fmt, i, str(out)) for i in order]
    with _progress(progress, len(order) * frames, f"synth {fmt} ({params.scenes} scenes)") as advance:
        if workers == 1:
            _use_world(world)
            for task in tasks:
                i, res = _run_scene(task)
                results[i] = res
                advance(frames)
        else:
            ctx = mp.get_context()  # fork on Linux (like DataLoader workers), spawn elsewhere
            with ctx.Pool(
                min(workers, len(tasks)), initializer=_init_worker, initargs=(params, seed)
            ) as pool:
                for i, res in pool.imap_unordered(_run_scene, tasks):
                    results[i] = res
                    advance(frames)
    ordered = [results[i] for i in range(params.scenes)]
    if fmt == "nuscenes":
        from bevlab.data.synth.nuscenes_writer import write_tables

        write_tables(out, version, world, ordered)
        split = {s: [p.name for p in world.scenes if p.split == s] for s in ("train", "val", "test")}
        write_json(out / version / "bevlab_split.json", split, indent=2)
    write_json(
        out / MANIFEST,
        {**identity, "preset": preset if isinstance(preset, str) else None, "complete": True},
        indent=2,
    )
    return out


class _progress:
    """A rich progress bar (or nothing) whose context value is ``advance(n)``."""

    def __init__(self, enabled: bool, total: int, description: str):
        self.enabled, self.total, self.description = enabled, total, description

    def __enter__(self):
        if not self.enabled:
            return lambda n: None
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        self.bar = Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("frames"),
            TimeRemainingColumn(),
        )
        self.bar.__enter__()
        task = self.bar.add_task(self.description, total=self.total)
        return lambda n: self.bar.advance(task, n)

    def __exit__(self, *exc):
        if self.enabled:
            self.bar.__exit__(*exc)
        return False
