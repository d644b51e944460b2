"""Grids on a SLURM cluster through submitit: every run a job, an orchestrator that submits and exits.

``bevlab ablate --backend submitit --partition gpu --gpus-per-run 1`` submits

- the grid's setup commands (generating the data, ...) as one CPU job, once (``OUT/setup.done`` marks it);
- every run as one job of a job array, started after the setup job succeeded (``--dependency afterok``):
  the job runs the run's ``bevlab fit`` and every ``bevlab test`` with :meth:`Runner.run_one`, the same
  subprocesses and files as the local backend (``run.json``, ``fit.log``, ``eval/<name>/results.json``,
  ...). A job that times out or is preempted is requeued and continues from ``last.ckpt``;

records the job of each run in ``OUT/jobs.json`` and exits. ``bevlab ablate ... --resume`` collects: it keeps
finished runs, leaves runs whose job is queued or running alone, submits every other run again (failed,
interrupted, never submitted) and writes the report of what finished. submitit's ``local`` cluster runs the
same jobs as processes of this machine (for trying a grid file and for tests).

The submitit job folders (the pickled calls, the jobs' own output) are ``OUT/jobs/<job id>/``.
"""

from __future__ import annotations

import datetime
import json
import logging
import os
import shlex
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bevlab.ablation.grid import Grid
from bevlab.ablation.plan import Run, read_status
from bevlab.ablation.subprocesses import GridRunError, Runner, Slot
from bevlab.io import atomic_write_json

log = logging.getLogger("bevlab.ablation")

CLUSTERS = ("slurm", "local")
"""submitit's executors bevlab uses: SLURM, or processes of this machine."""
JOBS_FILE = "jobs.json"
SETUP_DONE = "setup.done"


@dataclass(frozen=True)
class ClusterOptions:
    """How each run's job is submitted (``bevlab ablate --backend submitit`` options)."""

    cluster: str = "slurm"
    """``slurm`` or ``local`` (submitit's local executor: jobs as processes of this machine)."""
    partition: str | None = None
    gpus_per_run: int = 1
    """GPUs of each run's job (one node); a run's config with ``devices: N`` and ``strategy: ddp`` uses N."""
    cpus_per_run: int | None = None
    """CPU cores of each run's job (default: 8 per GPU, at least 8)."""
    timeout_min: int = 24 * 60
    """Time limit of each job; a job that reaches it is requeued and continues from ``last.ckpt``."""
    max_running: int | None = None
    """At most this many runs at a time (the job array's ``%`` limit); None: as the cluster allows."""
    slurm_args: Mapping[str, str] = field(default_factory=dict)
    """Further sbatch options without the dashes, e.g. ``{"account": "p1", "qos": "high", "mem": "64G"}``."""

    def __post_init__(self) -> None:
        """Refuse an unknown cluster, a negative GPU count and a time limit under a minute."""
        if self.cluster not in CLUSTERS:
            raise GridRunError(f"--cluster must be one of {', '.join(CLUSTERS)}, got {self.cluster!r}")
        if self.gpus_per_run < 0:
            raise GridRunError(f"--gpus-per-run must be >= 0, got {self.gpus_per_run}")
        if self.timeout_min < 1:
            raise GridRunError(f"--timeout-min must be >= 1, got {self.timeout_min}")

    @property
    def cpus(self) -> int:
        """CPU cores of each run's job: ``cpus_per_run``, or 8 per GPU and at least 8."""
        return self.cpus_per_run or max(8, 8 * self.gpus_per_run)

    def describe(self) -> str:
        """One line for the log and ``jobs.json``: where the jobs go and what each one gets."""
        where = f"SLURM partition {self.partition}" if self.partition else f"submitit {self.cluster}"
        gpus, cpus, minutes = self.gpus_per_run, self.cpus, self.timeout_min
        return f"{where}: one job per run, {gpus} GPU(s), {cpus} CPUs, {minutes} min"


# --------------------------------------------------------------------------------------------- the jobs
def job_slot(cpus: int) -> Slot:
    """The slot of a job: the GPUs SLURM gave it, its CPUs, and the environment of the runs' subprocesses.

    The GPUs are the job's ``CUDA_VISIBLE_DEVICES``, untouched. ``SLURM_JOB_NAME=interactive`` makes
    Lightning launch a run's DDP processes itself instead of waiting for ``srun`` tasks the job does not have
    (Lightning's documented switch).

    Args:
        cpus: the job's CPU cores when SLURM does not say (``SLURM_CPUS_PER_TASK``).
    """
    threads = int(os.environ.get("SLURM_CPUS_PER_TASK", "0")) or cpus
    job = os.environ.get("SLURM_JOB_ID") or os.environ.get("SUBMITIT_LOCAL_JOB_ID") or "?"
    label = f"job {job} on {os.uname().nodename}"
    return Slot(0, None, threads, label=label, env=(("SLURM_JOB_NAME", "interactive"),))


class _Requeued:
    """A job callable that submitit requeues, the same call again, when it times out or is preempted.

    submitit requeues a callable that has ``checkpoint``; the run continues from what its files say.
    """

    def checkpoint(self, *args: Any, **kwargs: Any):
        """The same call again, for submitit to requeue.

        Args:
            *args: the call's positional arguments.
            **kwargs: the call's keyword arguments.
        """
        from submitit.helpers import DelayedSubmission

        return DelayedSubmission(self, *args, **kwargs)


class RunJob(_Requeued):
    """A run's job: fit and every evaluation; calling it returns the run's status.

    It runs :meth:`Runner.run_one`, continuing from ``last.ckpt`` when the job was requeued.
    """

    def __init__(self, run: Run, launcher: Sequence[str], test_launcher: Sequence[str], cpus: int) -> None:
        """Remember what the job runs.

        Args:
            run: the run.
            launcher: the Python command that runs its ``-m bevlab fit`` (``python``, a ``torchrun`` line).
            test_launcher: the Python command that runs its ``-m bevlab test`` evaluations.
            cpus: the job's CPU cores when SLURM does not say.
        """
        self.run, self.cpus = run, cpus
        self.launcher, self.test_launcher = list(launcher), list(test_launcher)

    def __call__(self) -> dict:
        """Fit and evaluate the run in this job's slot; returns its status (``run.json``'s content)."""
        _log_to_stderr()
        slot = job_slot(self.cpus)
        runner = Runner([slot], self.launcher, self.test_launcher, resume=True)
        return runner.run_safely(self.run, slot)


class SetupJob(_Requeued):
    """The grid's setup commands (resumable, so a requeued job continues them); marks ``OUT/setup.done``."""

    def __init__(self, grid: Grid, out: Path) -> None:
        """Remember the grid and its output folder.

        Args:
            grid: the grid whose ``setup`` commands run.
            out: the grid's output folder (``setup.done`` is written there).
        """
        self.grid, self.out = grid, Path(out)

    def __call__(self) -> str:
        """Run the setup commands and write ``OUT/setup.done``; returns ``"done"``."""
        from bevlab.ablation.run_grid import run_setup

        _log_to_stderr()
        run_setup(self.grid, self.out)
        (self.out / SETUP_DONE).write_text(datetime.datetime.now().isoformat(timespec="seconds") + "\n")
        return "done"


def _log_to_stderr() -> None:
    logger = logging.getLogger("bevlab")
    if not logger.handlers:
        logging.basicConfig(level=logging.INFO, format="bevlab: %(levelname)s: %(message)s")


# ------------------------------------------------------------------------------------ submit, collect
class SubmititBackend:
    """Submits setup and run jobs, and tells whether a recorded job is still queued or running."""

    def __init__(self, out: Path, options: ClusterOptions) -> None:
        """Check that submitit is installed; the jobs' files go to ``OUT/jobs/<job id>``.

        Args:
            out: the grid's output folder.
            options: how each job is submitted.

        Raises:
            GridRunError: submitit is not installed.
        """
        try:
            import submitit
            import submitit.local.local
        except ImportError as err:
            raise GridRunError(
                "--backend submitit needs the submitit package: pip install 'bevlab[cluster]' (or submitit)"
            ) from err
        self.submitit = submitit
        self.out, self.options = Path(out), options
        self.folder = self.out / "jobs" / "%j"

    def _executor(self, name: str, gpus: int, cpus: int, extra: Mapping[str, str] = ()):
        o = self.options
        executor = self.submitit.AutoExecutor(folder=self.folder, cluster=o.cluster)
        executor.update_parameters(
            name=name, timeout_min=o.timeout_min, nodes=1, tasks_per_node=1, cpus_per_task=cpus
        )
        if gpus:
            executor.update_parameters(gpus_per_node=gpus)
        if o.cluster == "slurm":
            slurm: dict[str, Any] = {"slurm_additional_parameters": {**o.slurm_args, **dict(extra)}}
            if o.partition:
                slurm["slurm_partition"] = o.partition
            if o.max_running:
                slurm["slurm_array_parallelism"] = o.max_running
            executor.update_parameters(**slurm)
        return executor

    def submit_setup(self, grid: Grid) -> str:
        """Submit the grid's setup commands as one CPU job; returns its job id."""
        job = self._executor(f"{grid.path.stem}-setup", 0, self.options.cpus).submit(SetupJob(grid, self.out))
        return str(job.job_id)

    def wait(self, job_id: str) -> None:
        """Wait for a job of the local cluster (which knows no dependencies); raise when it failed."""
        job = self.submitit.local.local.LocalJob(self.folder, job_id)
        while self.active(job_id):
            time.sleep(0.5)
        if not job.paths.result_pickle.is_file():
            raise GridRunError(f"the setup job {job_id} ended without a result: see {job.paths.stderr}")
        outcome, value = self.submitit.core.utils.pickle_load(job.paths.result_pickle)
        if outcome != "success":
            raise GridRunError(f"the setup job {job_id} failed: {str(value).strip().splitlines()[-1]}")

    def submit_runs(
        self,
        grid: Grid,
        runs: Sequence[Run],
        launcher: Sequence[str],
        test_launcher: Sequence[str],
        after: str | None,
    ) -> list[str]:
        """One job per run (a job array on SLURM), after the job ``after`` succeeded; returns the job ids."""
        extra = {}
        if after and self.options.cluster == "slurm":  # a failed setup cancels them (--resume submits again)
            extra = {"dependency": f"afterok:{after}", "kill-on-invalid-dep": "yes"}
        executor = self._executor(grid.path.stem, self.options.gpus_per_run, self.options.cpus, extra)
        with executor.batch():
            jobs = [executor.submit(RunJob(run, launcher, test_launcher, self.options.cpus)) for run in runs]
        return [str(j.job_id) for j in jobs]

    def active(self, job_id: str) -> bool:
        """Whether the job is queued, running or requeued.

        An unknown SLURM job counts as active: it may not have reached the accounting yet.
        """
        if self.options.cluster == "slurm":
            return not self.submitit.SlurmJob(self.folder, job_id).watcher.is_done(job_id, mode="force")
        paths = self.submitit.core.utils.JobPaths(self.folder, job_id)
        return not paths.result_pickle.is_file() and _process_alive(int(job_id.split("_")[0]))


def _process_alive(pid: int) -> bool:
    """A running (not zombie) process of this machine."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        try:
            os.kill(pid, 0)
        except OSError:
            return False
        return True
    return stat.rsplit(")", 1)[-1].split()[0] not in ("Z", "X")


def run_done(run: Run) -> bool:
    """Whether a run's fit and every evaluation finished."""
    status = read_status(run)
    if (status.get("fit") or {}).get("status") != "done":
        return False
    evaluations = status.get("evaluations") or {}
    return all((evaluations.get(e.name) or {}).get("status") == "done" for e in run.evaluations)


def submit_grid(
    grid: Grid,
    out: Path,
    runs: Sequence[Run],
    options: ClusterOptions,
    launcher: Sequence[str],
    test_launcher: Sequence[str],
    resume: bool,
) -> tuple[list[Run], list[Run]]:
    """Submit what is left of the grid; ``OUT/jobs.json`` records every run's last job.

    Args:
        grid: the grid.
        out: its output folder.
        runs: the grid's runs; those done, and those whose recorded job is still active, are not submitted.
        options: how each job is submitted.
        launcher: the Python command that runs each ``-m bevlab fit`` (e.g. ``python``, a ``torchrun`` line).
        test_launcher: the Python command that runs each ``-m bevlab test`` evaluation.
        resume: continue the record of ``OUT/jobs.json`` (otherwise it starts anew).

    Returns:
        ``(submitted, still active)`` runs.
    """
    backend = SubmititBackend(out, options)
    record = _read_jobs(out) if resume else {}
    jobs: dict[str, Any] = record.setdefault("runs", {})
    todo, active = [], []
    for run in runs:
        key = _key(out, run)
        if run_done(run):
            continue
        job = (jobs.get(key) or {}).get("job")
        if job and backend.active(job):
            active.append(run)
        else:
            todo.append(run)
    if not todo:
        return [], active
    for run in todo:
        run.write_overlays()
    after = None
    if grid.setup and not (out / SETUP_DONE).is_file():
        setup = record.get("setup") or {}
        after = setup.get("job") if setup.get("job") and backend.active(setup["job"]) else None
        if after is None:
            after = backend.submit_setup(grid)
            record["setup"] = {"job": after, "submitted": _now()}
            _write_jobs(out, record)
            log.info("submitted the setup commands as job %s", after)
        if options.cluster == "local":
            backend.wait(after)
            after = None
    ids = backend.submit_runs(grid, todo, launcher, test_launcher, after)
    for run, job in zip(todo, ids, strict=True):
        jobs[_key(out, run)] = {"job": job, "submitted": _now(), "run": run.name}
    record.update(backend="submitit", cluster=options.cluster, options=options.describe())
    _write_jobs(out, record)
    return todo, active


def _key(out: Path, run: Run) -> str:
    return run.dir.resolve().relative_to(out.resolve()).as_posix()


def _now() -> str:
    return datetime.datetime.now().isoformat(timespec="seconds")


def _read_jobs(out: Path) -> dict:
    path = out / JOBS_FILE
    if not path.is_file():
        return {}
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise GridRunError(f"{path}: unreadable ({err}); remove it to submit every unfinished run") from err


def _write_jobs(out: Path, record: dict) -> None:
    atomic_write_json(out / JOBS_FILE, record, sort_keys=False)


def resume_command(argv: Sequence[str] | None = None) -> str:
    """The command that collects a submitted grid (the one given, with ``--resume``)."""
    args = list(sys.argv[1:] if argv is None else argv)
    return "bevlab " + shlex.join([*args, *(() if "--resume" in args else ("--resume",))])


__all__ = ["CLUSTERS", "ClusterOptions", "RunJob", "SetupJob", "SubmititBackend", "run_done", "submit_grid"]
