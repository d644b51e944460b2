"""``bevlab ceiling``: the best IoU each family of ablation rows can reach, without training.

The oracle ceilings of a data + model setting (docs/ceiling.md). The configs are those ``bevlab fit`` takes;
they are parsed by bevlab's LightningCLI parser with the same data links, so class paths, plugins and options
work as in training. The data module and the model are built as LightningCLI builds them, except the backbone
(a stand-in: its weights are never loaded) and the trainer (none); the oracles take the model's geometry.
"""

from __future__ import annotations

import argparse
import itertools
import logging
import textwrap
import time
from collections.abc import Sequence

import torch

log = logging.getLogger("bevlab")

ENV_PREFIX = "BEVLAB_CEILING_"
"""Environment variables ``BEVLAB_CEILING__<OPTION>`` set options of the configs (``__`` for the dots)."""
STAGES = {"val": ("validate", "val_dataloader"), "test": ("test", "test_dataloader")}
"""``--split`` -> (the data module's setup stage, its loader method)."""


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``bevlab ceiling``; options it does not know are passed on to the config parser."""
    from bevlab.evaluation import ORACLES

    parser = argparse.ArgumentParser(
        prog="bevlab ceiling",
        allow_abbrev=False,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=textwrap.fill(
            "Oracle ceilings of a setting: the IoU reached by perfect estimates at the resolution of each "
            "part of the network (image logits at stride 4, image features at stride 8, the BEV head at "
            "stride 4), passed through the network's own warps, temporal aggregation and upsampling, per "
            "class, depth band and setting (visible, FOV). Nothing is trained. See docs/ceiling.md.",
            width=100,
        )
        + "\n\noracles:\n"
        + "\n".join(f"  {k:<10} {v}" for k, v in ORACLES.items())
        + "\n\nOther options are passed to the configs' parser, e.g. --data.init_args.dataroot DIR.",
    )
    parser.add_argument(
        "--config",
        action="append",
        required=True,
        help="a config file as 'bevlab fit' takes them (repeatable; later files win)",
    )
    parser.add_argument(
        "--split", choices=list(STAGES), default="val", help="evaluation split (default: val)"
    )
    parser.add_argument("--limit-batches", type=int, default=None, help="only the first N batches")
    parser.add_argument(
        "--bands",
        default="1-15,15-30,30-50",
        help="depth bands z_min-z_max in metres, comma-separated (default: 1-15,15-30,30-50)",
    )
    parser.add_argument(
        "--oracles", nargs="+", choices=list(ORACLES), default=list(ORACLES), help="oracles (default: all)"
    )
    parser.add_argument(
        "--label-stride",
        type=int,
        default=1,
        help="stride of the image-level labels the image oracles average (sets the data module's "
        "image_label_stride; 0 keeps the config's; default: 1, full resolution)",
    )
    parser.add_argument("--results", default=None, help="write the results to FILE (.json, .csv or .md)")
    parser.add_argument("--device", default="cpu", help="cpu (default), cuda, cuda:1, or auto")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def load_setting(configs: Sequence[str], overrides: Sequence[str] = (), label_stride: int = 1):
    """``(task, datamodule)`` built as ``bevlab fit`` builds them, with a stand-in backbone and no trainer.

    Args:
        configs: the ``--config`` files, in order.
        overrides: further LightningCLI options (``--data.init_args.X V``, ``--model...``).
        label_stride: the data's ``image_label_stride`` when > 0; the configs' value otherwise.
    """
    from bevlab.cli.lightning import BEVLabCLI, run_lightning_cli
    from bevlab.evaluation.oracle import _NoBackbone
    from bevlab.models.base import Backbone

    def no_backbone(cls, *args, **kwargs) -> Backbone:
        return _NoBackbone()

    class CeilingCLI(BEVLabCLI):
        def init_parser(self, **kwargs):
            # options from BEVLAB_CEILING__<OPTION> (as fit's from BEVLAB_FIT__<OPTION>); without a subcommand
            # the plain prefix would read BEVLAB_DATA, the data home, as the --data option
            return super().init_parser(**{**kwargs, "env_prefix": ENV_PREFIX})

        def before_instantiate_classes(self) -> None:
            self.parser.add_instantiator(no_backbone, Backbone, subclasses=True, prepend=True)
            init_args = self.config.get("data", {}).get("init_args")
            if label_stride <= 0:
                return
            if init_args is not None and "image_label_stride" in init_args:
                init_args["image_label_stride"] = label_stride
            else:
                log.warning(
                    "the data module has no image_label_stride option: the image oracles average its image "
                    "labels as they come"
                )

        def instantiate_trainer(self, **kwargs):
            return None

    args = [a for c in configs for a in ("--config", c)] + list(overrides)
    cli = run_lightning_cli(args, run=False, cli_class=CeilingCLI)
    return cli.model, cli.datamodule


def split_name(datamodule, stage: str) -> str:
    """What the data module says the stage's data is (as ``bevlab validate`` / ``test`` name it)."""
    from bevlab.data.base import BEVDataModule

    if isinstance(datamodule, BEVDataModule):
        return datamodule.split_description(stage)
    return f"{stage} ({type(datamodule).__name__})"


def _device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def main(argv: Sequence[str]) -> int:
    """Run ``bevlab ceiling`` on ``argv`` (the arguments after the command name); returns the exit code."""
    parser = build_parser()
    cfg, overrides = parser.parse_known_args(list(argv))
    passed_on = ("--data", "--model", "--trainer", "--seed_everything")
    stray = [a for a in overrides if a.startswith("-") and not a.startswith(passed_on)]
    if stray:
        parser.error(f"unrecognized arguments: {' '.join(stray)}")

    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from bevlab.cli.lightning import prepare_once
    from bevlab.errors import ConfigError
    from bevlab.evaluation import OracleNet, ceiling_tables, compute_ceilings, write_ceiling_results
    from bevlab.metrics import parse_bands
    from bevlab.models.network import BEVNet
    from bevlab.plugins import load_builtins
    from bevlab.tasks import BEVSegmentationTask

    bands = parse_bands(cfg.bands)
    if cfg.limit_batches is not None and cfg.limit_batches < 1:
        raise ConfigError(f"must be >= 1, got {cfg.limit_batches}", field="--limit-batches")
    if cfg.results and not cfg.results.lower().endswith((".json", ".csv", ".md")):
        raise ConfigError(f"{cfg.results}: give a .json, .csv or .md file", field="--results")
    load_builtins()
    task, datamodule = load_setting(cfg.config, overrides, cfg.label_stride)
    net = getattr(task, "net", None)
    if not isinstance(task, BEVSegmentationTask) or not isinstance(net, (BEVNet, OracleNet)):
        raise ConfigError(
            f"the model is a {type(task).__name__}; the ceilings need a BEVSegmentationTask (its BEVNet "
            "geometry)",
            field="model.class_path",
        )
    oracle = net if isinstance(net, OracleNet) else OracleNet.from_net(net)
    stage = cfg.split
    setup_stage, loader_method = STAGES[stage]
    prepare_once(datamodule)  # as the CLI does before the trainer's stages (done already if a link read data)
    datamodule.setup(setup_stage)
    loader = getattr(datamodule, loader_method)()
    total = len(loader) if cfg.limit_batches is None else min(len(loader), cfg.limit_batches)
    name = split_name(datamodule, stage)
    start = time.perf_counter()
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, disable=cfg.no_progress) as progress:
        bar = progress.add_task(f"ceilings ({stage})", total=total)

        def batches():
            for batch in itertools.islice(loader, total):
                yield batch
                progress.advance(bar)

        results = compute_ceilings(
            oracle,
            batches(),
            task.class_names,
            task.thresholds.tolist(),
            bands,
            kinds=cfg.oracles,
            stage=stage,
            split=name,
            device=_device(cfg.device),
        )
    elapsed = time.perf_counter() - start
    console = Console()
    for table in ceiling_tables(results):
        console.print(table)
    log.info("ceilings of %d samples (%s) in %.1f s", results["samples"], name, elapsed)
    if cfg.results:
        path = write_ceiling_results(cfg.results, results)
        log.info("ceiling results written to %s", path)
    return 0
