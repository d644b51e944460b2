"""Ablation grids (``bevlab ablate``): train, test and sweep every row of a grid; write the paper's tables.

Every row is trained with several seeds as subprocesses; each run is tested with its saved config and best
checkpoint, evaluation-time options are swept, and the tables are written.

- :mod:`bevlab.ablation.grid` — the grid file (rows or axes, seeds, setup commands, sweeps, table columns);
- :mod:`bevlab.ablation.plan` — runs, their folders and their exact ``bevlab fit`` / ``bevlab test`` commands;
- :mod:`bevlab.ablation.subprocesses` — K concurrent subprocesses (GPU / CPU-thread slots), resume, failures;
- :mod:`bevlab.ablation.cluster` — the same runs as SLURM jobs (submitit);
- :mod:`bevlab.ablation.selection` — checkpoint selection on held-out data (the study protocol);
- :mod:`bevlab.ablation.report` — results.csv, sweeps.csv, results.md, sweeps.png;
- :mod:`bevlab.ablation.run_grid` — :func:`run_grid`, what `bevlab ablate` calls.

See docs/ablation.md.
"""

from bevlab.ablation.grid import Grid, GridError, Row, Sweep, SweepPoint, load_grid
from bevlab.ablation.plan import MAIN_EVAL, Evaluation, Run, plan_runs
from bevlab.ablation.report import components, write_report
from bevlab.ablation.run_grid import run_grid
from bevlab.ablation.selection import HeldOutSelection, read_selection
from bevlab.ablation.subprocesses import (
    GridRunError,
    Runner,
    Slot,
    best_checkpoint,
    last_checkpoint,
    make_slots,
)

__all__ = [
    "MAIN_EVAL",
    "Evaluation",
    "Grid",
    "GridError",
    "GridRunError",
    "HeldOutSelection",
    "Row",
    "Run",
    "Runner",
    "Slot",
    "Sweep",
    "SweepPoint",
    "best_checkpoint",
    "components",
    "last_checkpoint",
    "load_grid",
    "make_slots",
    "plan_runs",
    "read_selection",
    "run_grid",
    "write_report",
]
