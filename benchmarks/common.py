"""Helpers shared by the benchmark scripts: a task from model configs, timing, memory, the machine."""

from __future__ import annotations

import ctypes
import gc
import os
import platform
import resource
import statistics
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import torch
import yaml

from bevlab.data.protocol import OCCLUSION, STATIC_CLASSES
from bevlab.geometry import BEVGrid

REPO = Path(__file__).resolve().parents[1]
STATIC_NAMES = (*STATIC_CLASSES, OCCLUSION)
"""The quickstart's and the paper's static setting: 6 static classes + occlusion."""
SIZES = {
    "quickstart": {"model": [REPO / "configs/model/light.yaml"], "image_size": (96, 176)},
    "paper": {"model": [REPO / "configs/model/deeplab.yaml"], "image_size": (448, 800)},
}
"""The issue's two sizes: the quickstart (light model, 96 x 176) and the paper (DeepLabV3+, 448 x 800)."""


def model_init_args(config_files: Sequence[Path]) -> dict:
    """The task's ``init_args`` of ``model:`` in the config files, merged as the CLI would (later files win;
    a component's ``init_args`` merge, its other keys are replaced)."""
    init_args: dict = {}
    for path in config_files:
        model = (yaml.safe_load(Path(path).read_text()) or {}).get("model", {})
        for key, value in (model.get("init_args") or {}).items():
            if isinstance(value, dict) and isinstance(init_args.get(key), dict) and "class_path" in value:
                merged = dict(init_args[key])
                merged.update({k: v for k, v in value.items() if k != "init_args"})
                merged["init_args"] = {**init_args[key].get("init_args", {}), **value.get("init_args", {})}
                init_args[key] = merged
            else:
                init_args[key] = value
    return init_args


def build_task(
    config_files: Sequence[Path],
    names: Sequence[str] = STATIC_NAMES,
    grid: BEVGrid | None = None,
    **overrides,
):
    """A :class:`~bevlab.tasks.BEVSegmentationTask` from model config files (random weights, nothing
    downloads), with ``overrides`` of its init args (e.g. ``aggregator={"class_path": ...}``)."""
    from lightning.pytorch.cli import instantiate_module

    from bevlab.tasks import BEVSegmentationTask

    grid = grid or BEVGrid()
    init_args = model_init_args(config_files)
    init_args.pop("optimizer", None)
    init_args.pop("lr_scheduler", None)
    backbone = init_args.get("backbone")
    if isinstance(backbone, dict) and "weights" in backbone.get("init_args", {}):
        backbone["init_args"]["weights"] = None
    init_args.update(overrides)
    static = [n for n in names if n in STATIC_CLASSES]
    config = {
        "_class_path": "bevlab.tasks.BEVSegmentationTask",
        **init_args,
        "class_names": list(names),
        "static_classes": static,
        "object_classes": [n for n in names if n not in static and n != OCCLUSION],
        "grid": grid.to_dict(),
    }
    return instantiate_module(BEVSegmentationTask, config)


def device_of(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def timed(fn: Callable[[], object], steps: int, device: torch.device, warmup: int = 1) -> float:
    """Median seconds of ``steps`` calls of ``fn`` after ``warmup`` calls (GPU work included)."""
    for _ in range(warmup):
        fn()
    sync(device)
    times = []
    for _ in range(steps):
        start = time.perf_counter()
        fn()
        sync(device)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _status_mb(field: str) -> float | None:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith(f"{field}:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return None


def _reset_peak_rss() -> bool:
    """Return freed heap memory to the OS and reset the peak resident memory (Linux >= 4.0: ``5`` into
    ``/proc/self/clear_refs``); False where that is not possible."""
    gc.collect()
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass
    try:
        Path("/proc/self/clear_refs").write_text("5")
    except OSError:
        return False
    return _status_mb("VmHWM") is not None


class PeakMemory:
    """Peak memory of a block above what was in use when it began: GPU memory allocated by torch on CUDA; on
    the CPU the peak resident memory of the process (its high-water mark is reset when the block begins;
    where the kernel does not allow that, the growth of the peak since the process started)."""

    def __init__(self, device: torch.device) -> None:
        self.device = device
        self.mb = float("nan")

    def __enter__(self) -> PeakMemory:
        if self.device.type == "cuda":
            sync(self.device)
            torch.cuda.reset_peak_memory_stats(self.device)
            self._start = torch.cuda.memory_allocated(self.device) / 2**20
        elif _reset_peak_rss():
            self._start = _status_mb("VmRSS")
            self._field = "VmHWM"
        else:
            self._start = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
            self._field = None
        return self

    def __exit__(self, *exc) -> None:
        if self.device.type == "cuda":
            sync(self.device)
            self.mb = torch.cuda.max_memory_allocated(self.device) / 2**20 - self._start
        elif self._field is not None:
            self.mb = _status_mb(self._field) - self._start
        else:
            self.mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024 - self._start


def load_average() -> str:
    one, five, fifteen = os.getloadavg()
    return f"{one:.2f} {five:.2f} {fifteen:.2f}"


def machine(device: torch.device) -> str:
    """One line about the machine: CPU model and cores, torch threads, GPU, load average."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    gpu = torch.cuda.get_device_name(device) if device.type == "cuda" else "no GPU"
    return (
        f"{cpu}, {os.cpu_count()} cores, torch {torch.__version__} with {torch.get_num_threads()} threads, "
        f"{gpu}; load average {load_average()}"
    )
