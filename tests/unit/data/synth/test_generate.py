"""generate(): deterministic bytes, independent of workers, resumable after an interruption, refuses folders
made otherwise."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from bevlab.data.synth import SynthError, generate
from bevlab.data.synth.runner import MANIFEST

TINY = dict(preset="tiny", scenes=2, samples_per_scene=2, image_size=(48, 80), progress=False)


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> dict[str, bytes]:
    return _files(generate(tmp_path_factory.mktemp("ref") / "out", "nuscenes", seed=7, **TINY))


def test_same_seed_same_bytes_and_workers_do_not_matter(tmp_path, reference):
    again = _files(generate(tmp_path / "b", "nuscenes", seed=7, workers=2, **TINY))
    assert again.keys() == reference.keys()
    table = "v1.0-synth/sample_annotation.json"
    image = next(k for k in reference if k.endswith(".jpg"))
    assert again[table] == reference[table] and again[image] == reference[image]
    assert again == reference


def test_other_seed_other_world(tmp_path, reference):
    other = _files(generate(tmp_path / "c", "nuscenes", seed=8, **TINY))
    image = next(k for k in other if k.endswith(".jpg"))
    assert other["v1.0-synth/sample_annotation.json"] != reference["v1.0-synth/sample_annotation.json"]
    assert image not in reference or other[image] != reference[image]


def test_interrupted_run_resumes_to_identical_files(tmp_path, reference, monkeypatch):
    from bevlab.data.synth import nuscenes_writer

    real = nuscenes_writer.write_scene
    calls = []

    def flaky(world, index, root):
        calls.append(index)
        if len(calls) == 2:
            raise KeyboardInterrupt  # the user pressed Ctrl-C while the second scene was rendering
        return real(world, index, root)

    monkeypatch.setattr(nuscenes_writer, "write_scene", flaky)
    out = tmp_path / "d"
    with pytest.raises(KeyboardInterrupt):
        generate(out, "nuscenes", seed=7, **TINY)
    assert not (out / "v1.0-synth").exists()  # no tables: nothing looks complete
    manifest = json.loads((out / MANIFEST).read_text())
    assert manifest["complete"] is False
    assert not [p for p in out.rglob("*") if ".tmp" in p.name]  # no half-written files left behind
    monkeypatch.setattr(nuscenes_writer, "write_scene", real)
    generate(out, "nuscenes", seed=7, **TINY)  # the rerun finishes the job ...
    assert _files(out) == reference  # ... with exactly the files of an uninterrupted run
    generate(out, "nuscenes", seed=7, **TINY)  # a complete folder is left as it is
    assert _files(out) == reference


def test_refuses_folders_it_did_not_make_or_made_otherwise(tmp_path, reference):
    made = tmp_path / "made"
    generate(made, "nuscenes", seed=7, **TINY)
    with pytest.raises(SynthError, match=r"made.*other arguments.*seed \(there: 7, now: 8\)"):
        generate(made, "nuscenes", seed=8, **TINY)
    with pytest.raises(SynthError, match="params.scenes"):
        generate(made, "nuscenes", seed=7, **{**TINY, "scenes": 3})
    with pytest.raises(SynthError, match="format"):
        generate(made, "av2", seed=7, **TINY)
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(SynthError, match=r"foreign is not empty and was not written by 'bevlab synth'"):
        generate(foreign, "nuscenes", **TINY)
    assert (foreign / "notes.txt").read_text() == "mine"
    for bad, message in (
        (dict(fmt="kitti"), "unknown format"),
        (dict(preset="huge"), "unknown preset"),
        (dict(scenes=0), "invalid scenes"),
        (dict(workers=0), "workers"),
    ):
        args = {**TINY, **bad}
        with pytest.raises(SynthError, match=message):
            generate(tmp_path / "x", args.pop("fmt", "nuscenes"), **args)
