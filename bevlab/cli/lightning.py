"""bevlab's LightningCLI: fit / validate / test / predict with ``class_path`` configs."""

from __future__ import annotations

from collections.abc import Sequence

from lightning.pytorch.cli import LightningArgumentParser, LightningCLI

from bevlab.data.base import BEVDataModule


class BEVLabCLI(LightningCLI):
    """LightningCLI in subclass mode for models and data modules.

    Components are injected by ``class_path``; plugin classes resolve by short name because
    :func:`bevlab.plugins.load_plugins` ran before parsing. Every option can also be set from an environment
    variable ``BEVLAB_<COMMAND>__<OPTION>`` (e.g. ``BEVLAB_FIT__TRAINER__MAX_EPOCHS``).
    """

    def add_arguments_to_parser(self, parser: LightningArgumentParser) -> None:
        """Hook for links between data and model options (sizes that come from the data)."""


def run_lightning_cli(args: Sequence[str] | None, run: bool = True) -> BEVLabCLI:
    """Run LightningCLI on ``args`` (``None``: ``sys.argv[1:]``)."""
    return BEVLabCLI(
        model_class=None,
        datamodule_class=BEVDataModule,
        subclass_mode_model=True,
        subclass_mode_data=True,
        save_config_kwargs={"overwrite": True},
        parser_kwargs={"prog": "bevlab", "default_env": True, "env_prefix": "BEVLAB"},
        args=None if args is None else list(args),
        run=run,
    )
