"""Run a grid: every run as subprocesses (``bevlab fit``, then ``bevlab test`` per evaluation), K at a time.

Subprocesses make a run behave exactly as on the command line: Lightning's multi-device launchers, SLURM and
torchrun work inside them, and a crash or an out-of-memory stays in its run. A failed run is recorded (its
error and log) and the grid goes on; ``resume`` skips what finished and continues interrupted training from
``last.ckpt``.
"""

from __future__ import annotations

import logging
import os
import re
import shlex
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from queue import Queue

import yaml

from bevlab.ablation.plan import (
    MAIN_EVAL,
    Evaluation,
    Run,
    changes_nothing,
    read_status,
    write_status,
)
from bevlab.config_files import deep_merge

log = logging.getLogger("bevlab.ablation")


class GridRunError(RuntimeError):
    """The grid cannot run (its output folder, its setup); nothing of finished runs is lost."""


@dataclass(frozen=True)
class Slot:
    """What one of the K concurrent runs sees: its GPUs, its CPU threads and further environment variables.

    ``gpus`` None means the CPU, or what the environment gives (e.g. a cluster job's GPUs).
    """

    index: int
    gpus: tuple[str, ...] | None
    threads: int
    label: str | None = None
    """How logs name it (default: slot index and devices)."""
    env: tuple[tuple[str, str], ...] = ()

    def environment(self) -> dict[str, str]:
        """The environment of a run's subprocesses: this one's, with the slot's threads, GPUs and variables.

        ``OMP_NUM_THREADS`` / ``MKL_NUM_THREADS`` are set to the slot's threads unless the caller set
        ``OMP_NUM_THREADS``; ``CUDA_VISIBLE_DEVICES`` to its GPUs when it has some.
        """
        env = dict(os.environ)
        if "OMP_NUM_THREADS" not in os.environ:
            env["OMP_NUM_THREADS"] = env["MKL_NUM_THREADS"] = str(self.threads)
        if self.gpus is not None:
            env["CUDA_VISIBLE_DEVICES"] = ",".join(self.gpus)
        env.update(self.env)
        return env

    def describe(self) -> str:
        """How logs and ``run.json`` name the slot, e.g. ``slot 0: GPU 0,1, 8 threads``."""
        if self.label is not None:
            return f"{self.label}, {self.threads} threads"
        devices = f"GPU {','.join(self.gpus)}" if self.gpus else "CPU"
        return f"slot {self.index}: {devices}, {self.threads} threads"


def visible_gpus() -> list[str]:
    """GPU ids this process may use: ``CUDA_VISIBLE_DEVICES`` when set, else every CUDA device torch sees."""
    if "CUDA_VISIBLE_DEVICES" in os.environ:
        return [g for g in os.environ["CUDA_VISIBLE_DEVICES"].split(",") if g.strip() and g.strip() != "-1"]
    try:
        import torch

        return [str(i) for i in range(torch.cuda.device_count())]
    except Exception:  # noqa: BLE001 - no CUDA runtime: CPU
        return []


def make_slots(parallel: int, gpus: Sequence[str] | None = None, cores: int | None = None) -> list[Slot]:
    """``parallel`` slots, each with an equal share of the visible GPUs and of the CPU cores.

    Args:
        parallel: the number of runs at a time (>= 1).
        gpus: the GPU ids to share (None: :func:`visible_gpus`); none: CPU slots.
        cores: the CPU cores to share as ``OMP_NUM_THREADS`` (None: those this process may use).

    Raises:
        GridRunError: ``parallel`` < 1, or fewer GPUs than slots.
    """
    if parallel < 1:
        raise GridRunError(f"--parallel must be >= 1, got {parallel}")
    gpus = visible_gpus() if gpus is None else list(gpus)
    cores = cores or len(os.sched_getaffinity(0))
    threads = max(1, cores // parallel)
    if not gpus:
        return [Slot(i, None, threads) for i in range(parallel)]
    share = len(gpus) // parallel
    if share == 0:
        raise GridRunError(f"--parallel {parallel} needs {parallel} GPUs, {len(gpus)} are visible ({gpus})")
    return [Slot(i, tuple(gpus[i * share : (i + 1) * share]), threads) for i in range(parallel)]


def error_summary(log_file: Path, returncode: int) -> str:
    """The last error of a subprocess log, for the status and the report.

    That is a Python exception line, or an argument error (jsonargparse) with its most specific (most
    indented) detail line; else the log's last lines.

    Args:
        log_file: the subprocess's log.
        returncode: its exit code (quoted in the summary).
    """
    try:
        lines = [ln.rstrip() for ln in log_file.read_text(errors="replace").splitlines() if ln.strip()]
    except OSError:
        lines = []
    pattern = re.compile(r"^(\w+\.)*\w*(Error|Exception|Interrupt)\b|^error:|Killed")
    for i in range(len(lines) - 1, -1, -1):
        if pattern.search(lines[i]):
            message = lines[i].strip()
            block = []
            for line in lines[i + 1 :]:
                if not line.startswith(" "):
                    break
                block.append(line)
            if message.startswith("error:") and block:
                detail = max(block, key=lambda ln: len(ln) - len(ln.lstrip()))
                message = f"{message} ... {detail.strip()}"
            return f"{message[:600]} (exit code {returncode}; see {log_file})"
    tail = " | ".join(ln.strip() for ln in lines[-2:])[:400]
    return f"exit code {returncode}: {tail or 'no output'} (see {log_file})"


def best_checkpoint(folder: Path) -> Path:
    """The best checkpoint ModelCheckpoint recorded in ``folder``, else the newest checkpoint itself.

    The best path is read from the callback state of ``last.ckpt`` or of the newest checkpoint.

    Raises:
        FileNotFoundError: ``folder`` holds no checkpoint.
    """
    import torch

    files = sorted(folder.glob("*.ckpt"), key=lambda p: p.stat().st_mtime)
    if not files:
        raise FileNotFoundError(f"no checkpoint in {folder}")
    newest = folder / "last.ckpt" if (folder / "last.ckpt").is_file() else files[-1]
    state = torch.load(newest, map_location="cpu", weights_only=True)
    for key, value in (state.get("callbacks") or {}).items():
        best = value.get("best_model_path") if key.startswith("ModelCheckpoint") else None
        if best:
            for candidate in (Path(best), folder / Path(best).name):
                if candidate.is_file():
                    return candidate.resolve()
    return newest.resolve()


def last_checkpoint(folder: Path) -> Path:
    """``last.ckpt`` (ModelCheckpoint's ``save_last``), else the newest checkpoint."""
    if (folder / "last.ckpt").is_file():
        return (folder / "last.ckpt").resolve()
    files = sorted(folder.glob("*.ckpt"), key=lambda p: p.stat().st_mtime)
    if not files:
        raise FileNotFoundError(f"no checkpoint in {folder}")
    return files[-1].resolve()


class Runner:
    """Executes runs on slots; ``on_event(run, text, done_steps)`` reports progress (from worker threads)."""

    def __init__(
        self,
        slots: Sequence[Slot],
        launcher: Sequence[str] = (sys.executable,),
        test_launcher: Sequence[str] = (sys.executable,),
        resume: bool = False,
        on_event: Callable[[Run, str, int], None] | None = None,
    ) -> None:
        """Set up the runner; nothing runs before :meth:`run_all` or :meth:`run_one`.

        Args:
            slots: the slots runs take turns on (one run per slot at a time).
            launcher: the Python command that runs each ``-m bevlab fit`` (e.g. a ``torchrun`` line).
            test_launcher: the Python command that runs each ``-m bevlab test``.
            resume: continue an interrupted fit from its ``last.ckpt``.
            on_event: called with the run, a short text and the steps done so far.
        """
        self.slots, self.launcher, self.test_launcher = list(slots), list(launcher), list(test_launcher)
        self.resume = resume
        self.on_event = on_event or (lambda run, text, done: None)
        self._procs: set[subprocess.Popen] = set()
        self._lock = threading.Lock()
        self._stop = threading.Event()

    # ------------------------------------------------------------------------------------------- a grid
    def run_all(self, runs: Sequence[Run]) -> None:
        """Run every run on the next free slot; Ctrl-C stops them all (:meth:`stop`) and is raised again."""
        free: Queue[Slot] = Queue()
        for slot in self.slots:
            free.put(slot)

        def job(run: Run) -> None:
            slot = free.get()
            try:
                if not self._stop.is_set():
                    self.run_safely(run, slot)
            finally:
                free.put(slot)

        with ThreadPoolExecutor(max_workers=len(self.slots)) as pool:
            futures = [pool.submit(job, r) for r in runs]
            try:
                for f in futures:
                    while not f.done():
                        time.sleep(0.2)
                    f.result()
            except KeyboardInterrupt:
                self.stop()
                raise

    def stop(self) -> None:
        """Stop: queued runs do not start, running subprocesses are terminated.

        Their runs stay unfinished, and ``--resume`` continues them.
        """
        self._stop.set()
        with self._lock:
            procs = [p for p in self._procs if p.poll() is None]
        for proc in procs:
            proc.terminate()
        for proc in procs:  # Lightning finishes its step first; give it a while, then kill
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()

    # -------------------------------------------------------------------------------------------- a run
    def run_safely(self, run: Run, slot: Slot) -> dict:
        """:meth:`run_one`, with an unexpected error recorded in the run's status instead of raised.

        One broken run must not stop the grid.
        """
        try:
            return self.run_one(run, slot)
        except Exception as err:  # noqa: BLE001
            log.exception("%s: failed", run.name)
            status = read_status(run) if run.status_file.is_file() else {}
            status["error"] = f"{type(err).__name__}: {err}"
            write_status(run, status)
            self.on_event(run, "FAILED", 1 + len(run.evaluations))
            return status

    def run_one(self, run: Run, slot: Slot) -> dict:
        """Fit the run (unless a finished fit's checkpoint exists), then every evaluation not done yet.

        An evaluation whose options change nothing of the main one shares its results.

        Args:
            run: the run.
            slot: where its subprocesses run.

        Returns:
            The run's status, as written to its ``run.json``.

        Raises:
            GridRunError: the run's folder was made from other configs.
        """
        status = read_status(run)
        fingerprint = run.fingerprint()
        if status and status.get("fingerprint") != fingerprint:
            raise GridRunError(
                f"{run.dir} was made from other configs (they changed since): remove that folder or "
                "use another --out"
            )
        status.pop("error", None)  # of an earlier attempt
        status.update(row=run.row.name, seed=run.seed, fingerprint=fingerprint)
        status.setdefault("evaluations", {})
        fit = status.get("fit") or {}
        checkpoint = Path(fit["checkpoint"]) if fit.get("checkpoint") else None
        if fit.get("status") != "done" or checkpoint is None or not checkpoint.is_file():
            fit = self._fit(run, slot, status)
            if fit["status"] != "done":
                return status
            checkpoint = Path(fit["checkpoint"])
        else:
            self.on_event(run, "trained (kept)", 1)
        saved = yaml.safe_load(run.saved_config.read_text()) or {}
        main_config = deep_merge(saved, run.evaluations[0].config)
        for i, evaluation in enumerate(run.evaluations):
            previous = status["evaluations"].get(evaluation.name) or {}
            if previous.get("status") == "done" and Path(previous.get("results", "")).is_file():
                self.on_event(run, f"{evaluation.name} (kept)", 2 + i)
                continue
            if self._stop.is_set():
                return status
            if evaluation.name != MAIN_EVAL and changes_nothing(main_config, evaluation.config):
                main = status["evaluations"].get(MAIN_EVAL) or {}
                status["evaluations"][evaluation.name] = {**main, "same_as": MAIN_EVAL}
                write_status(run, status)
                self.on_event(run, f"{evaluation.name} = {MAIN_EVAL}", 2 + i)
                continue
            status["evaluations"][evaluation.name] = self._test(run, evaluation, checkpoint, slot, i)
            write_status(run, status)
        return status

    def _fit(self, run: Run, slot: Slot, status: dict) -> dict:
        run.write_overlays()
        last = run.dir / "checkpoints" / "last.ckpt"
        resume_from = last if self.resume and last.is_file() else None
        command = run.fit_command(self.launcher, resume_from)
        status["fit"] = {"status": "running", "command": shlex.join(command), "slot": slot.describe()}
        write_status(run, status)
        self.on_event(run, "fit" + (" (continuing from last.ckpt)" if resume_from else ""), 0)
        start = time.perf_counter()
        rc = self._call(command, run.fit_log, slot)
        fit = {**status["fit"], "seconds": round(time.perf_counter() - start, 1), "returncode": rc}
        if rc == 0:
            try:
                if not run.saved_config.is_file():
                    raise FileNotFoundError(f"bevlab fit wrote no {run.saved_config}")
                folder = run.dir / "checkpoints"
                chosen = last_checkpoint(folder) if run.selection == "last" else best_checkpoint(folder)
                fit.update(status="done", checkpoint=str(chosen), selection=run.selection)
                fit["config"] = str(run.saved_config)
            except (FileNotFoundError, RuntimeError, KeyError) as err:
                fit.update(status="failed", error=str(err))
        else:
            fit.update(status="failed", error=error_summary(run.fit_log, rc))
        status["fit"] = fit
        write_status(run, status)
        if fit["status"] == "done":
            self.on_event(run, f"trained in {fit['seconds']:.0f} s", 1)
        else:
            log.error("%s: fit failed: %s", run.name, fit["error"])
            self.on_event(run, "fit FAILED", 1 + len(run.evaluations))
        return fit

    def _test(self, run: Run, evaluation: Evaluation, checkpoint: Path, slot: Slot, i: int) -> dict:
        folder = run.eval_dir(evaluation)
        folder.mkdir(parents=True, exist_ok=True)
        results = folder / "results.json"
        results.unlink(missing_ok=True)
        if evaluation.config:
            (folder / "overlay.yaml").write_text(yaml.safe_dump(evaluation.config, sort_keys=False))
        command = run.test_command(evaluation, checkpoint, self.test_launcher)
        self.on_event(run, evaluation.name, 1 + i)
        start = time.perf_counter()
        rc = self._call(command, folder / "test.log", slot)
        out = {
            "command": shlex.join(command),
            "checkpoint": str(checkpoint),
            "seconds": round(time.perf_counter() - start, 1),
            "returncode": rc,
        }
        if rc == 0 and results.is_file():
            out.update(status="done", results=str(results))
        else:
            error = error_summary(folder / "test.log", rc) if rc else f"bevlab test wrote no {results}"
            out.update(status="failed", error=error)
            log.error("%s: %s failed: %s", run.name, evaluation.name, error)
        self.on_event(run, f"{evaluation.name} {'done' if rc == 0 else 'FAILED'}", 2 + i)
        return out

    def _call(self, command: list[str], log_file: Path, slot: Slot) -> int:
        if self._stop.is_set():
            return -15
        log_file.parent.mkdir(parents=True, exist_ok=True)
        with open(log_file, "w") as out:
            out.write(f"$ {shlex.join(command)}\n# {slot.describe()}\n")
            out.flush()
            try:
                proc = subprocess.Popen(
                    command,
                    stdout=out,
                    stderr=subprocess.STDOUT,
                    env=slot.environment(),
                    stdin=subprocess.DEVNULL,
                )
            except OSError as err:
                out.write(f"error: cannot start {command[0]}: {err}\n")
                return 127
            with self._lock:
                self._procs.add(proc)
            try:
                return proc.wait()
            finally:
                with self._lock:
                    self._procs.discard(proc)
