"""``bevlab ablate``: run an ablation grid and write the paper's tables (see docs/ablation.md)."""

from __future__ import annotations

import shlex

from bevlab.cli.parsing import CommandParser


def build_parser() -> CommandParser:
    """The parser of ``bevlab ablate``: the grid, the output folder and how the runs are launched."""
    parser = CommandParser(
        prog="bevlab ablate",
        description="Train every row of an ablation grid with several seeds (each run: 'bevlab fit', then "
        "'bevlab test' with the run's saved config and best checkpoint, as subprocesses), evaluate its "
        "sweeps, and write results.csv, results.md (the paper's table layout) and sweeps.png into --out.",
    )
    parser.add_argument(
        "--grid",
        required=True,
        help="grid file, e.g. configs/ablations/static_cpu.yaml, or a shipped grid by name: "
        "ablations/static_cpu",
    )
    parser.add_argument("--out", required=True, help="output folder (one subfolder per run)")
    parser.add_argument(
        "--parallel",
        type=int,
        default=1,
        help="runs at a time: one GPU share each when GPUs are visible (CUDA_VISIBLE_DEVICES), else an equal "
        "share of the CPU cores (OMP_NUM_THREADS)",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue a grid in --out: finished runs and evaluations are kept, failed ones rerun, "
        "interrupted training continues from last.ckpt",
    )
    parser.add_argument("--seeds", type=int, nargs="+", default=None, help="seeds (default: the grid's)")
    parser.add_argument("--rows", nargs="+", default=None, help="only these rows of the grid (by name)")
    parser.add_argument(
        "--overlay",
        action="append",
        default=None,
        help="extra config file (or shipped config name) for every run, after the grid's (e.g. your "
        "dataroot); repeatable",
    )
    parser.add_argument("--dry-run", action="store_true", help="print the commands, run nothing")
    parser.add_argument(
        "--launcher",
        default=None,
        help="command that replaces 'python' for bevlab fit, e.g. 'srun -n1 --gpus-per-task 1 python' or "
        "'torchrun --standalone --nproc_per_node 4'",
    )
    parser.add_argument(
        "--test-launcher",
        default=None,
        help="the same for bevlab test, which runs on one device; default: python",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress display (log lines only)")
    cluster = parser.add_argument_group(
        "cluster",
        "--backend submitit: every run (fit and tests) a SLURM job; ablate exits after submitting "
        "and --resume collects the results (docs/ablation.md, 'On a cluster')",
    )
    cluster.add_argument(
        "--backend",
        choices=["local", "submitit"],
        default="local",
        help="local: runs as subprocesses of this command (--parallel at a time); submitit: as cluster jobs",
    )
    cluster.add_argument(
        "--cluster",
        choices=["slurm", "local"],  # bevlab.ablation.cluster.CLUSTERS (imported when used)
        default="slurm",
        help="submitit's executor: slurm, or local (jobs as processes of this machine, to try a grid)",
    )
    cluster.add_argument("--partition", default=None, help="SLURM partition of the jobs")
    cluster.add_argument("--gpus-per-run", type=int, default=1, help="GPUs of each run's job (one node)")
    cluster.add_argument(
        "--cpus-per-run", type=int, default=None, help="CPU cores of each run's job (default: 8 per GPU)"
    )
    cluster.add_argument(
        "--timeout-min",
        type=int,
        default=24 * 60,
        help="time limit of each job in minutes (a job that reaches it is requeued, from last.ckpt)",
    )
    cluster.add_argument(
        "--max-running", type=int, default=None, help="at most this many runs at a time (a job array limit)"
    )
    cluster.add_argument(
        "--slurm-arg",
        action="append",
        default=None,
        metavar="KEY=VALUE",
        help="a further sbatch option without the dashes, e.g. account=myproj, qos=high, mem=64G; repeatable",
    )
    return parser


def cluster_options(cfg):
    """The submitit backend's options, or None for the local backend.

    Args:
        cfg: the parsed options of ``bevlab ablate`` (``--backend``, ``--cluster``, ``--slurm-arg`` ...).

    Returns:
        :class:`~bevlab.ablation.cluster.ClusterOptions` built from the options; None for ``--backend local``.

    Raises:
        GridRunError: a ``--slurm-arg`` that is not ``KEY=VALUE``.
    """
    if cfg.backend == "local":
        return None
    from bevlab.ablation.cluster import ClusterOptions
    from bevlab.ablation.subprocesses import GridRunError

    extra = {}
    for item in cfg.slurm_arg or ():
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise GridRunError(f"--slurm-arg {item!r}: expected KEY=VALUE, e.g. account=myproj")
        extra[key.strip().lstrip("-")] = value
    return ClusterOptions(
        cluster=cfg.cluster,
        partition=cfg.partition,
        gpus_per_run=cfg.gpus_per_run,
        cpus_per_run=cfg.cpus_per_run,
        timeout_min=cfg.timeout_min,
        max_running=cfg.max_running,
        slurm_args=extra,
    )


def main(argv: list[str]) -> int:
    """Run ``bevlab ablate`` on ``argv`` (the arguments after the command name); returns the exit code."""
    cfg = build_parser().parse_args(argv)
    from bevlab.ablation import GridError, GridRunError, run_grid
    from bevlab.cli import fail
    from bevlab.config_files import resolve_config
    from bevlab.errors import writable_folder

    if not cfg.dry_run:
        writable_folder(cfg.out)
    try:
        return run_grid(
            resolve_config(cfg.grid),  # a shipped grid by name: ablations/static_cpu
            cfg.out,
            parallel=cfg.parallel,
            resume=cfg.resume,
            seeds=cfg.seeds,
            rows=cfg.rows,
            overlays=[resolve_config(o) for o in cfg.overlay or ()],
            dry_run=cfg.dry_run,
            launcher=shlex.split(cfg.launcher) if cfg.launcher else None,
            test_launcher=shlex.split(cfg.test_launcher) if cfg.test_launcher else None,
            command="bevlab ablate " + shlex.join(argv),
            progress=not cfg.no_progress,
            cluster=cluster_options(cfg),
        )
    except (GridError, GridRunError) as err:
        return fail(str(err), err)
