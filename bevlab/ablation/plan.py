"""The runs of a grid, their folders and the exact ``bevlab fit`` / ``bevlab test`` commands.

Folder of a grid (``--out``)::

    OUT/grid.json                          the grid as run (files, rows, seeds, command)
    OUT/setup.log                          output of the grid's setup commands
    OUT/<row>/seed<k>/run.json             status of the run (fit and every evaluation), errors, times
    OUT/<row>/seed<k>/run.yaml             the runner's own overlay (seed, logger, no progress bar)
    OUT/<row>/seed<k>/overlay<i>.yaml      inline overlays of the grid
    OUT/<row>/seed<k>/fit.log              everything bevlab fit printed
    OUT/<row>/seed<k>/config.yaml          the run's config as LightningCLI saved it (what ran)
    OUT/<row>/seed<k>/checkpoints/         ModelCheckpoint's files
    OUT/<row>/seed<k>/selection.json       what selects the tested checkpoint, on which data
    OUT/<row>/seed<k>/eval/<name>/         test.log, overlay.yaml, results.json, config.yaml of an evaluation
"""

from __future__ import annotations

import copy
import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from bevlab.ablation.grid import Grid, Overlay, Row
from bevlab.config_files import deep_merge
from bevlab.io import atomic_write_json

MAIN_EVAL = "test"
"""Name of the main evaluation of every run (the run's own evaluation settings)."""


@dataclass(frozen=True)
class Evaluation:
    """One ``bevlab test`` of a trained run: the main test or a sweep point."""

    name: str
    config: dict
    """Fragment on top of the run's saved config (the grid's ``test`` and the point's options)."""
    sweep: str | None = None
    x: float | None = None


@dataclass
class Run:
    """One trained model: a row of the grid with one seed, and its evaluations."""

    row: Row
    seed: int
    dir: Path
    configs: tuple[Path, ...]
    """Config files of ``bevlab fit`` in order: the grid's base, the row's overlays (inline ones written as
    files in the run folder), extra overlays of the command line."""
    inline: dict[Path, dict] = field(default_factory=dict)
    evaluations: list[Evaluation] = field(default_factory=list)
    selection: str = "best"
    """Which checkpoint the evaluations test: ``best`` on val (checked to be held out) or ``last``."""

    @property
    def name(self) -> str:
        """How logs and the report name the run: ``<row> / seed <seed>``."""
        return f"{self.row.name} / seed {self.seed}"

    @property
    def status_file(self) -> Path:
        """``run.json``: the run's fit and evaluations (status, commands, checkpoint, results)."""
        return self.dir / "run.json"

    @property
    def own_overlay(self) -> Path:
        """``run.yaml``: the runner's overlay (:meth:`own_overlay_config`), the last config of the fit."""
        return self.dir / "run.yaml"

    @property
    def saved_config(self) -> Path:
        """``config.yaml``: the config ``bevlab fit`` saved, which every evaluation starts from."""
        return self.dir / "config.yaml"

    @property
    def fit_log(self) -> Path:
        """``fit.log``: the output of the run's ``bevlab fit``."""
        return self.dir / "fit.log"

    def eval_dir(self, evaluation: Evaluation) -> Path:
        """``eval/<name>``: the folder of one evaluation (its log, overlay and ``results.json``)."""
        return self.dir / "eval" / evaluation.name

    def own_overlay_config(self) -> dict:
        """The runner's overlay: the seed, a logger writing into the run folder, and no progress bar.

        The TensorBoard logger's folder is the run folder, so that config.yaml and checkpoints/ land there;
        there is no progress bar because the logs are files.
        """
        root = str(self.dir.resolve())
        return {
            "seed_everything": self.seed,
            "trainer": {
                "default_root_dir": root,
                "enable_progress_bar": False,
                "logger": {
                    "class_path": "lightning.pytorch.loggers.TensorBoardLogger",
                    "init_args": {"save_dir": root, "name": "", "version": ""},
                },
            },
        }

    def fingerprint(self) -> str:
        """Identity of the training: the content of every config in order and the runner's overlay.

        A resumed grid refuses a run folder whose fingerprint differs (its configs were edited since).
        """
        h = hashlib.sha256()
        for path in self.configs:
            content = self.inline.get(path)
            h.update(
                json.dumps(content, sort_keys=True).encode() if content is not None else path.read_bytes()
            )
            h.update(b"\0")
        h.update(json.dumps(self.own_overlay_config(), sort_keys=True).encode())
        if self.selection != "best":  # (so that fingerprints of grids made before selection stay the same)
            h.update(f"selection={self.selection}".encode())
        return h.hexdigest()[:16]

    def write_overlays(self) -> None:
        """Write the row's inline overlays and the runner's overlay (``run.yaml``) into the run folder."""
        self.dir.mkdir(parents=True, exist_ok=True)
        for path, content in self.inline.items():
            path.write_text(yaml.safe_dump(content, sort_keys=False))
        self.own_overlay.write_text(yaml.safe_dump(self.own_overlay_config(), sort_keys=False))

    # commands
    def fit_command(self, launcher: Sequence[str], resume_from: Path | None = None) -> list[str]:
        """The ``bevlab fit`` command of the run: its configs and the held-out selection check.

        The :class:`~bevlab.ablation.HeldOutSelection` callback is appended to the configs' callbacks; it
        refuses to select a checkpoint on data the test reports.

        Args:
            launcher: the Python command that runs ``-m bevlab fit`` (e.g. ``python``, a ``torchrun`` line).
            resume_from: a checkpoint to continue from (``--ckpt_path``), or None.
        """
        cmd = [*launcher, "-m", "bevlab", "fit"]
        for path in (*self.configs, self.own_overlay):
            cmd += ["--config", str(path)]
        check = {"class_path": "bevlab.ablation.HeldOutSelection", "init_args": {"selection": self.selection}}
        cmd.append(f"--trainer.callbacks+={json.dumps(check)}")
        if resume_from is not None:
            cmd += ["--ckpt_path", str(resume_from)]
        return cmd

    def test_command(self, evaluation: Evaluation, checkpoint: Path, launcher: Sequence[str]) -> list[str]:
        """The ``bevlab test`` command of one evaluation, with the run's saved config and ``checkpoint``.

        It runs single-process (exact numbers), writes the results to ``eval/<name>/results.json`` and has no
        logger (the saved config.yaml of the test goes to the eval folder).

        Args:
            evaluation: the evaluation (its config fragment is given as a further ``--config``).
            checkpoint: the checkpoint to test.
            launcher: the Python command that runs ``-m bevlab test``.
        """
        folder = self.eval_dir(evaluation).resolve()
        cmd = [*launcher, "-m", "bevlab", "test", "--config", str(self.saved_config.resolve())]
        if evaluation.config:
            cmd += ["--config", str(folder / "overlay.yaml")]
        return [
            *cmd,
            "--ckpt_path",
            str(checkpoint),
            "--results",
            str(folder / "results.json"),
            "--trainer.logger",
            "false",
            "--trainer.devices",
            "1",
            "--trainer.num_nodes",
            "1",
            "--trainer.strategy",
            "auto",
            "--trainer.enable_progress_bar",
            "false",
            "--trainer.default_root_dir",
            str(folder),
        ]


def plan_runs(
    grid: Grid,
    out: Path,
    seeds: Sequence[int] | None = None,
    rows: Sequence[str] | None = None,
    extra_overlays: Sequence[Path] = (),
) -> list[Run]:
    """Every run of the grid (rows x seeds, optionally restricted), with its evaluations, seed by seed."""
    selected = [grid.row(n) for n in rows] if rows else list(grid.rows)
    out = Path(out).resolve()
    runs = []
    # seed-major: every row gets its first seed before any row gets its second (a partial grid is a table)
    for seed in seeds if seeds else grid.seeds:
        for row in selected:
            folder = out / row.slug / f"seed{seed}"
            configs: list[Path] = list(grid.base)
            inline: dict[Path, dict] = {}
            for i, overlay in enumerate(row.overlays):
                configs.append(_overlay_file(folder, i, overlay, inline))
            configs += [Path(p).resolve() for p in extra_overlays]
            run = Run(row, seed, folder, tuple(configs), inline, selection=grid.selection)
            run.evaluations = evaluations(grid, row)
            runs.append(run)
    return runs


def _overlay_file(folder: Path, i: int, overlay: Overlay, inline: dict[Path, dict]) -> Path:
    if isinstance(overlay, dict):
        path = folder / f"overlay{i}.yaml"
        inline[path] = overlay
        return path
    return overlay


def evaluations(grid: Grid, row: Row) -> list[Evaluation]:
    """The main test and every sweep point that applies to the row."""
    out = [Evaluation(MAIN_EVAL, copy.deepcopy(grid.test))]
    for sweep in grid.sweeps:
        if sweep.applies_to(row):
            for point in sweep.points:
                out.append(
                    Evaluation(
                        f"{sweep.name}={point.slug}",
                        deep_merge(grid.test, point.config),
                        sweep=sweep.name,
                        x=point.x,
                    )
                )
    return out


def changes_nothing(saved_config: dict, fragment: dict) -> bool:
    """Whether ``fragment`` sets only values the saved config already has.

    Such an evaluation equals the main test and is not run again.
    """
    return deep_merge(saved_config, fragment) == saved_config


def read_status(run: Run) -> dict[str, Any]:
    """The content of the run's ``run.json`` (empty before its first fit).

    Raises:
        ValueError: the file is not valid JSON (the message says to remove it).
    """
    if not run.status_file.is_file():
        return {}
    try:
        return json.loads(run.status_file.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{run.status_file}: unreadable ({err}); remove it to rerun the run") from err


def write_status(run: Run, status: dict[str, Any]) -> None:
    """Write ``status`` to the run's ``run.json`` (atomically: a reader never sees half a file)."""
    atomic_write_json(run.status_file, status, sort_keys=False)
