"""``run_grid``: plan, check the output folder, run the setup commands and the runs, write the report."""

from __future__ import annotations

import contextlib
import datetime
import json
import logging
import shlex
import signal
import subprocess
import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from bevlab.ablation.grid import Grid, load_grid
from bevlab.ablation.plan import Run, plan_runs, read_status
from bevlab.ablation.report import write_report
from bevlab.ablation.subprocesses import GridRunError, Runner, make_slots

if TYPE_CHECKING:
    from bevlab.ablation.cluster import ClusterOptions

log = logging.getLogger("bevlab.ablation")


def run_grid(
    grid_path: str | Path,
    out: str | Path,
    *,
    parallel: int = 1,
    resume: bool = False,
    seeds: Sequence[int] | None = None,
    rows: Sequence[str] | None = None,
    overlays: Sequence[str | Path] = (),
    dry_run: bool = False,
    launcher: Sequence[str] | None = None,
    test_launcher: Sequence[str] | None = None,
    command: str | None = None,
    progress: bool = True,
    cluster: ClusterOptions | None = None,
) -> int:
    """Run (or with ``dry_run`` print) a grid into ``out``, and write its report.

    Returns 0 when every run and evaluation finished, 1 when some failed (they are recorded in results.md /
    results.csv), 130 when interrupted. With ``cluster`` (the submitit backend,
    :mod:`bevlab.ablation.cluster`) the runs are submitted as jobs and this returns at once: 0 after
    submitting; with ``resume`` 0 when every run finished, else :data:`JOBS_PENDING` (jobs are queued or
    running; ``--resume`` again later).

    Args:
        grid_path: the grid file.
        out: the output folder (one subfolder per run).
        parallel: runs at a time (local backend), each on an equal share of the GPUs or CPU cores.
        resume: continue a grid in ``out``: finished runs are kept, failed ones rerun, interrupted training
            continues from ``last.ckpt``.
        seeds: the seeds (None: the grid's).
        rows: only these rows of the grid, by name (None: all).
        overlays: further config files applied to every run, after the row's overlays.
        dry_run: print the runs and their commands; run nothing.
        launcher: the Python command that runs each ``-m bevlab fit`` (None: this interpreter).
        test_launcher: the Python command that runs each ``-m bevlab test`` (None: this interpreter).
        command: the command line shown in the report (None: a ``bevlab ablate`` line of ``grid_path``
            and ``out``).
        progress: show a progress display.
        cluster: submit the runs as jobs with these options (None: local subprocesses).

    Raises:
        GridError: a bad grid file.
        GridRunError: the folder holds runs and ``resume`` is off, a run's configs changed since it was
            trained, or a setup command failed.
    """
    grid = load_grid(grid_path)
    out = Path(out)
    runs = plan_runs(grid, out, seeds, rows, [Path(p) for p in overlays])
    launcher = list(launcher or [sys.executable])
    test_launcher = list(test_launcher or [sys.executable])
    command = command or f"bevlab ablate --grid {grid_path} --out {out}"
    if dry_run:
        _print_plan(grid, runs, launcher, test_launcher)
        return 0
    _check_out(out, runs, resume)
    if cluster is not None:
        return _submit(grid, out, runs, cluster, launcher, test_launcher, resume, command)
    slots = make_slots(parallel)
    out.mkdir(parents=True, exist_ok=True)
    _write_grid_record(out, grid, runs, command, [s.describe() for s in slots])
    run_setup(grid, out)
    try:
        with _Display(runs, enabled=progress) as display, _sigterm_as_interrupt():
            runner = Runner(slots, launcher, test_launcher, resume=resume, on_event=display.event)
            runner.run_all(runs)
    except KeyboardInterrupt:
        write_report(out, grid, runs, command)
        log.error("grid %s interrupted: the report holds what finished; --resume continues it", out)
        return 130
    files = write_report(out, grid, runs, command)
    failed = _failures(runs)
    log.info(
        "grid %s: %d runs, %d failures; %s", out, len(runs), len(failed), ", ".join(map(str, files.values()))
    )
    for line in failed:
        log.error(line)
    return 1 if failed else 0


JOBS_PENDING = 3
"""Exit status of ``bevlab ablate --backend submitit --resume`` while jobs are queued or running."""


def _submit(
    grid: Grid,
    out: Path,
    runs: Sequence[Run],
    cluster: ClusterOptions,
    launcher: list[str],
    test_launcher: list[str],
    resume: bool,
    command: str,
) -> int:
    """The submitit backend: submit what is left, write the report of what finished."""
    from bevlab.ablation.cluster import submit_grid

    out.mkdir(parents=True, exist_ok=True)
    if not resume or not (out / "grid.json").is_file():
        _write_grid_record(out, grid, runs, command, [cluster.describe()])
    submitted, active = submit_grid(grid, out, runs, cluster, launcher, test_launcher, resume)
    files = write_report(out, grid, runs, command)
    collect = command if "--resume" in command.split() else f"{command} --resume"
    if submitted or active:
        log.info(
            "grid %s: %d run(s) submitted now, %d queued or running before; %d of %d finished. Collect the "
            "results with: %s",
            out,
            len(submitted),
            len(active),
            len(runs) - len(submitted) - len(active),
            len(runs),
            collect,
        )
        return JOBS_PENDING if resume else 0
    log.info("grid %s: every run finished; %s", out, ", ".join(map(str, files.values())))
    return 0


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """Make SIGTERM (kill, SLURM's time limit) stop the grid like Ctrl-C, inside the block.

    Running subprocesses are terminated and ``--resume`` continues their runs later.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _print_plan(grid: Grid, runs: Sequence[Run], launcher: list[str], test_launcher: list[str]) -> None:
    for cmd in grid.setup:
        print(shlex.join([sys.executable, "-m", "bevlab", *cmd]))
    for run in runs:
        print(f"\n# {run.name} -> {run.dir}")
        print(shlex.join(run.fit_command(launcher)))
        for evaluation in run.evaluations:
            cmd = run.test_command(evaluation, Path("<best checkpoint>"), test_launcher)
            print(
                shlex.join(cmd) + (f"   # with {json.dumps(evaluation.config)}" if evaluation.config else "")
            )


def _check_out(out: Path, runs: Sequence[Run], resume: bool) -> None:
    existing = [r for r in runs if r.status_file.is_file()]
    if existing and not resume:
        raise GridRunError(
            f"{out} already holds runs of this grid (e.g. {existing[0].dir}): pass --resume to continue it, "
            "or choose another --out"
        )
    for run in existing:
        if read_status(run).get("fingerprint") != run.fingerprint():
            raise GridRunError(
                f"{run.dir} was trained from other configs (a config file or the grid changed since): remove "
                "that folder to retrain it, or use another --out"
            )


def _write_grid_record(
    out: Path, grid: Grid, runs: Sequence[Run], command: str, slots: Sequence[str]
) -> None:
    record = {
        "command": command,
        "started": datetime.datetime.now().isoformat(timespec="seconds"),
        "grid": str(grid.path.resolve()),
        "grid_text": grid.path.read_text(),
        "slots": list(slots),
        "runs": [{"row": r.row.name, "seed": r.seed, "folder": str(r.dir)} for r in runs],
    }
    (out / "grid.json").write_text(json.dumps(record, indent=2) + "\n")


def run_setup(grid: Grid, out: Path) -> None:
    """The grid's setup commands (e.g. generating the dataset), in order; they must be resumable."""
    if not grid.setup:
        return
    with open(out / "setup.log", "a") as f:
        for cmd in grid.setup:
            command = [sys.executable, "-m", "bevlab", *cmd]
            log.info("setup: %s", shlex.join(command))
            f.write(f"$ {shlex.join(command)}\n")
            f.flush()
            rc = subprocess.call(command, stdout=f, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
            if rc != 0:
                raise GridRunError(
                    f"setup command 'bevlab {shlex.join(cmd)}' failed (exit code {rc}): see {f.name}"
                )


def _failures(runs: Sequence[Run]) -> list[str]:
    lines = []
    for run in runs:
        status = read_status(run)
        fit = status.get("fit") or {}
        if status.get("error") or fit.get("status") != "done":
            lines.append(f"{run.name}: {status.get('error') or fit.get('error') or 'not finished'}")
            continue
        for name, ev in (status.get("evaluations") or {}).items():
            if ev.get("status") != "done":
                lines.append(f"{run.name}: {name}: {ev.get('error')}")
        missing = [e.name for e in run.evaluations if e.name not in (status.get("evaluations") or {})]
        if missing:
            lines.append(f"{run.name}: evaluations not run: {', '.join(missing)}")
    return lines


class _Display:
    """A rich progress line per run (status text, steps done, time) and one for the grid."""

    def __init__(self, runs: Sequence[Run], enabled: bool = True):
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

        self.progress = Progress(
            TextColumn("{task.description}"),
            BarColumn(bar_width=20),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            disable=not enabled,
        )
        self.total = sum(1 + len(r.evaluations) for r in runs)
        self.grid_task = self.progress.add_task("[bold]grid[/bold]", total=self.total)
        self.tasks = {}
        self.done: dict[int, int] = {}
        width = max(len(r.name) for r in runs)
        self.width = width
        for r in runs:
            self.tasks[id(r)] = self.progress.add_task(
                f"{r.name:<{width}}  queued", total=1 + len(r.evaluations), start=False
            )
            self.done[id(r)] = 0

    def __enter__(self) -> _Display:
        self.progress.start()
        return self

    def __exit__(self, *exc) -> None:
        self.progress.stop()

    def event(self, run: Run, text: str, done: int) -> None:
        task = self.tasks[id(run)]
        self.progress.start_task(task)
        self.done[id(run)] = done
        self.progress.update(task, description=f"{run.name:<{self.width}}  {text}", completed=done)
        self.progress.update(self.grid_task, completed=sum(self.done.values()))
        log.info("%s: %s", run.name, text)
