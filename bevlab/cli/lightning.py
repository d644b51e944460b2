"""bevlab's LightningCLI: fit / validate / test / predict with ``class_path`` configs."""

from __future__ import annotations

import logging
import os
import sys
import traceback
import weakref
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import lightning as L
from lightning.pytorch.cli import LightningArgumentParser, LightningCLI, SaveConfigCallback

from bevlab.cli.class_paths import find_unresolved, format_unresolved
from bevlab.cli.parsing import OneLineErrors, check_config_files
from bevlab.config_files import resolve_config_args
from bevlab.data.base import BEVDataModule
from bevlab.errors import BEVLabError, ConfigError

log = logging.getLogger("bevlab")

DATA_LINKS: dict[str, str] = {
    "class_names": "model.init_args.class_names",
    "static_classes": "model.init_args.static_classes",
    "object_classes": "model.init_args.object_classes",
    "grid": "model.init_args.grid",
    "class_frequencies": "model.init_args.class_frequencies",
}
"""Data-module attributes linked into the model's init args when the data module is instantiated (a method,
such as ``class_frequencies()``, reads the data: the CLI runs ``prepare_data()`` before, see
:func:`prepare_once`)."""


def _plain(value: Any) -> Any:
    """Checkpoint-safe plain values (hparams are loaded with ``weights_only=True``)."""
    if hasattr(value, "to_dict"):
        return value.to_dict()
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): float(v) for k, v in value.items()}
    return value


def prepare_once(data: L.LightningDataModule) -> None:
    """Run ``data.prepare_data()`` once per data module, on the local rank 0 only.

    Local rank 0 is the process the trainer would call it on, once per node. The model needs statistics of
    the data (``class_frequencies``) when it is built, before ``trainer.fit`` calls ``prepare_data``; so the
    CLI prepares the data (e.g. generates the built-in synthetic world) as the first use of the data module,
    and ``setup`` / the statistics only read what exists. Processes of other local ranks read what rank 0
    made: the trainer's own DDP launcher starts them only after this process has built the model; under
    ``torchrun`` or ``srun``, where all start at once, make the data first (docs/data.md).

    Args:
        data: the data module the model's statistics are read from.
    """
    if data in _PREPARED:
        return
    if int(os.environ.get("LOCAL_RANK", os.environ.get("SLURM_LOCALID", "0")) or 0) == 0:
        data.prepare_data()
    _PREPARED.add(data)


_PREPARED: weakref.WeakSet = weakref.WeakSet()


def _data_attribute(name: str):
    def get(data: BEVDataModule) -> Any:
        value = getattr(data, name, None)
        if callable(value):  # e.g. class_frequencies() reads a statistics file: the data must exist
            prepare_once(data)
            value = value()
        return _plain(value)

    get.__name__ = f"data_{name}"
    return get


COMPONENT_ROOTS: dict[str, type] = {"model": L.LightningModule, "data": BEVDataModule}
"""Top-level options whose ``class_path`` (and nested components) :mod:`bevlab.cli.class_paths` checks."""


class BEVLabArgumentParser(OneLineErrors, LightningArgumentParser):
    """LightningCLI's parser with one clear message (exit code 2) for a ``class_path`` that does not resolve.

    A class path that no installed package provides, or whose short name several packages share, gets that
    message instead of jsonargparse's nested union error; other parse errors are one line too
    (:class:`~bevlab.cli.parsing.OneLineErrors`).
    """

    invocation: tuple[list[str], str] | None = None
    """The command line and working directory of the parse (jsonargparse changes directory into the config
    files it reads)."""

    def parse_args(self, args: Sequence[str] | None = None, *pos: Any, **kwargs: Any):
        """Parse ``args`` (``None``: ``sys.argv[1:]``), with shipped configs resolved by their names.

        The command line and working directory are kept in :attr:`invocation` for the error messages.

        Args:
            args: the command line after the program name.
            *pos: passed on to jsonargparse's ``parse_args``.
            **kwargs: passed on to jsonargparse's ``parse_args``.
        """
        # --config NAME: a shipped config by name (bevlab.config_files), unless a file of that name exists
        args = resolve_config_args(sys.argv[1:] if args is None else args)
        self.invocation = (list(args), os.getcwd())
        return super().parse_args(args, *pos, **kwargs)

    def error(self, message: str, ex: Exception | None = None):
        """Exit (code 2) with the unresolved class paths of the command line, or one line of ``message``.

        Args:
            message: jsonargparse's message.
            ex: the exception behind it, if any.
        """
        if self.exit_on_error:
            args, cwd = self.invocation or (sys.argv[1:], os.getcwd())
            unresolved = [u for u in find_unresolved(args, COMPONENT_ROOTS, cwd) if u.value in message]
            if unresolved:
                self._logger.error(message)
                sys.stderr.write(format_unresolved(unresolved, prog="bevlab"))
                raise SystemExit(2)
        super().error(message, ex)


class BEVLabSaveConfig(SaveConfigCallback):
    """LightningCLI's ``config.yaml`` in the run's folder, but none from a run without a folder of its own.

    ``validate``/``test``/``predict`` without a logger and without ``--trainer.default_root_dir`` write no
    ``config.yaml``: it would land in the working directory.
    """

    def setup(self, trainer: L.Trainer, pl_module: L.LightningModule, stage: str) -> None:
        """Save the config as Lightning does, unless the stage is not ``fit`` and the run has no folder.

        Args:
            trainer: the trainer (its loggers and ``default_root_dir`` decide the run's folder).
            pl_module: the model.
            stage: ``fit``, ``validate``, ``test`` or ``predict``.
        """
        from bevlab.callbacks import run_folder

        if stage != "fit" and run_folder(trainer) is None:
            return
        super().setup(trainer, pl_module, stage)


class BEVLabCLI(LightningCLI):
    """LightningCLI in subclass mode for models and data modules.

    Components are injected by ``class_path``; plugin classes resolve by short name because
    :func:`bevlab.plugins.load_plugins` ran before parsing. Every option can also be set from an environment
    variable ``BEVLAB_<COMMAND>__<OPTION>`` (e.g. ``BEVLAB_FIT__TRAINER__MAX_EPOCHS``).
    """

    def add_arguments_to_parser(self, parser: LightningArgumentParser) -> None:
        """Link the class layout, the grid and the class frequencies from the data module into the model.

        The links apply when the data module is instantiated, so they are not options of the model (the data
        decides) and they land in the checkpoint's hyperparameters as plain values.
        """
        for attribute, target in DATA_LINKS.items():
            parser.link_arguments(
                "data", target, compute_fn=_data_attribute(attribute), apply_on="instantiate"
            )
        # every subcommand has it, so that a run's saved config.yaml (from fit) also parses for test
        parser.add_argument(
            "--results",
            type=str | None,
            default=None,
            help="validate/test: write the IoU results (per class and means, visible and FOV settings) to "
            "this JSON file (layout: bevlab.metrics.results)",
        )

    def _prepare_subcommand_parser(
        self, klass: type, subcommand: str, **kwargs: Any
    ) -> LightningArgumentParser:
        """Lightning's subcommand parser, with ``--verbose false`` as the default of ``validate``/``test``.

        The console gets one IoU table, bevlab's (``IoUTable``), not also Lightning's list of the same
        metrics as fractions (``--verbose true`` brings it back).
        """
        parser = super()._prepare_subcommand_parser(klass, subcommand, **kwargs)
        if subcommand in ("validate", "test"):
            parser.set_defaults(verbose=False)
        return parser

    def instantiate_trainer(self, **kwargs: Any) -> L.Trainer:
        """The trainer of the configuration, with two changes to its callbacks.

        - A configuration that lists none of bevlab's reporting callbacks (``bevlab.callbacks``: IoU table,
          validation pictures, skipped samples, early-stop notice) gets all of them with their defaults
          (:func:`bevlab.callbacks.default_callbacks`); one that lists any of them gets exactly its list.
        - Under ``fast_dev_run`` the ``ModelCheckpoint`` callbacks are left out: Lightning 2.6 skips their
          checkpoints but still writes ``last.ckpt`` at the end, into ``checkpoints/`` of the working
          directory.
        """
        from lightning.pytorch.callbacks import ModelCheckpoint

        from bevlab.callbacks import REPORTING_CALLBACKS, default_callbacks

        config = self._get(self.config_init, "trainer", default={})
        given = kwargs.pop("callbacks", config.get("callbacks"))
        callbacks = [] if given is None else list(given) if isinstance(given, list) else [given]
        if not any(isinstance(c, REPORTING_CALLBACKS) for c in callbacks):
            callbacks += default_callbacks()
        if config.get("fast_dev_run"):
            callbacks = [c for c in callbacks if not isinstance(c, ModelCheckpoint)]
        return super().instantiate_trainer(callbacks=callbacks, **kwargs)

    def _parse_ckpt_path(self) -> None:
        """The model is built from the given configs and options; ``--ckpt_path`` provides its weights.

        Lightning >= 2.3 parses the checkpoint's hyperparameters over the parsed config here, so options
        given on the command line, such as ``bevlab test --config run/config.yaml --ckpt_path X
        --model.init_args.eval_pose_noise_std 0.5`` or ``thresholds``, would be silently replaced by the
        values the run was trained with. bevlab's model is always configured (subclass mode), from the run's
        saved ``config.yaml`` when evaluating a run, so the checkpoint adds nothing but that override: skip
        it. A config that does not match the checkpoint's architecture fails when the weights load.
        """

    def _write_results(self) -> None:
        path = self.config[self.subcommand].get("results")
        if not path:
            return
        from bevlab.metrics import write_results

        stage = "val" if self.subcommand == "validate" else "test"
        results = getattr(self.model, "evaluation_results", {}).get(stage)
        if results is None:
            raise RuntimeError(
                f"--results {path}: the model computed no {stage} IoU results (is it a BEVSegmentationTask, "
                "and did the data module yield any batch?)"
            )
        if self.trainer.is_global_zero:
            write_results(path, results)
            log.info("IoU results written to %s", path)

    def before_instantiate_classes(self) -> None:
        """Refuse learning rates that are not finite and positive (torch accepts 0 and trains nothing)."""
        config = self.config[self.subcommand] if self.subcommand else self.config
        tree = config.as_dict() if hasattr(config, "as_dict") else dict(config)
        for option, value in _numbers_named(tree, LEARNING_RATE_KEYS):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < float("inf"):
                raise ConfigError(
                    f"must be a finite learning rate > 0, got {value!r}", field=option,
                    hint="e.g. 1.0e-4 (configs/base.yaml)",
                )  # fmt: skip

    def _run_subcommand(self, subcommand: str) -> None:
        """Lightning's subcommand, with Ctrl-C as a :class:`KeyboardInterrupt` that says how to resume.

        Lightning turns Ctrl-C into ``sys.exit(1)`` after its own line; the interrupt's text says where the
        last checkpoint is and the command that resumes from it.
        """
        import signal

        handler = signal.getsignal(signal.SIGINT)
        try:
            super()._run_subcommand(subcommand)
        except SystemExit:
            trainer = getattr(self, "trainer", None)
            if trainer is None or not trainer.interrupted:
                raise
            signal.signal(signal.SIGINT, handler)  # Lightning ignores Ctrl-C from its first one on
            raise KeyboardInterrupt(resume_hint(trainer, subcommand, sys.argv[1:])) from None

    def before_fit(self) -> None:
        """Refuse ``--results`` and a checkpoint that does not fit; give the early-stop notice the command."""
        if self.config["fit"].get("results"):
            raise ConfigError("--results applies to validate and test, not fit")
        self._check_checkpoint()
        from bevlab.callbacks import StoppedEarlyNotice

        invocation = getattr(self.parser, "invocation", None)
        for callback in self.trainer.callbacks:
            if isinstance(callback, StoppedEarlyNotice) and invocation is not None:
                callback.command = list(invocation[0])  # the notice gives the command that continues

    def after_validate(self) -> None:
        """Write ``--results`` (the val IoU results), when given."""
        self._write_results()

    def after_test(self) -> None:
        """Write ``--results`` (the test IoU results), when given."""
        self._write_results()

    def instantiate_classes(self) -> None:
        """Build the components; a user error of one of them comes out with the full option name.

        jsonargparse wraps a :class:`~bevlab.errors.BEVLabError` raised by a component in its own
        ``ValueError``; the error is raised again with its field prefixed (``data.init_args.X``).
        """
        try:
            super().instantiate_classes()
        except ValueError as err:
            found = _user_error(err)
            if found is None:
                raise
            raise _with_component(found) from None

    def _check_checkpoint(self) -> None:
        """Refuse a ``--ckpt_path`` that is not a checkpoint or does not fit the configured model.

        A missing file, a folder, a truncated file or random bytes, or a checkpoint whose class list, grid or
        network differ from the configured ones, fail before any data is read (otherwise the run fails later
        with a traceback deep in torch).
        """
        ckpt = self.config.get(self.subcommand, {}).get("ckpt_path") if self.subcommand else None
        if not ckpt or str(ckpt) in LIGHTNING_CKPT_NAMES:
            return
        check_checkpoint_layout(Path(str(ckpt)), self.model)

    def before_validate(self) -> None:
        """Refuse a ``--ckpt_path`` that does not fit the model (:meth:`_check_checkpoint`)."""
        self._check_checkpoint()

    def before_test(self) -> None:
        """Refuse a ``--ckpt_path`` that does not fit the model (:meth:`_check_checkpoint`)."""
        self._check_checkpoint()

    def before_predict(self) -> None:
        """Refuse a ``--ckpt_path`` that does not fit the model (:meth:`_check_checkpoint`)."""
        self._check_checkpoint()


LIGHTNING_CKPT_NAMES = ("last", "best", "hpc", "registry")
"""``--ckpt_path`` values Lightning resolves itself."""


def check_checkpoint_layout(ckpt: Path, model: L.LightningModule) -> None:
    """Check that ``ckpt`` is a readable checkpoint of ``model``'s classes, grid and network.

    Args:
        ckpt: the ``--ckpt_path`` file.
        model: the configured model (its ``class_names`` and ``grid`` linked from the data module).

    Raises:
        BEVLabError: (option ``--ckpt_path``) the file is not a readable checkpoint, its ``class_names`` or
            ``grid`` hyperparameters differ from ``model``'s, or its weights do not fit ``model`` (the
            message names the options that differ).
    """
    from bevlab.inference.checkpoint import check_weights_fit, read_checkpoint

    content = read_checkpoint(ckpt, "--ckpt_path")
    saved = content.get("hyper_parameters") or {}
    hint = "pass the data options the checkpoint was trained with (its run's config.yaml), or another one"
    want = tuple(getattr(model, "class_names", ()))
    have = tuple(saved.get("class_names") or ())
    if have and want and have != want:
        raise ConfigError(
            f"was trained for classes {list(have)}, but the data module gives {list(want)}",
            path=ckpt,
            field="--ckpt_path",
            hint=hint,
        )
    grid = getattr(model, "grid", None)
    have_grid = saved.get("grid")
    if grid is not None and isinstance(have_grid, dict) and hasattr(grid, "to_dict"):
        if {k: float(v) for k, v in have_grid.items()} != {k: float(v) for k, v in grid.to_dict().items()}:
            raise ConfigError(
                f"was trained on the grid {have_grid}, but the data module's grid is {grid.to_dict()}",
                path=ckpt,
                field="--ckpt_path",
                hint=hint,
            )
    check_weights_fit(content, model, ckpt, "--ckpt_path")


def _user_error(err: BaseException) -> BEVLabError | None:
    """The :class:`BEVLabError` in ``err``'s chain of causes, if any."""
    seen: set[int] = set()
    while err is not None and id(err) not in seen:
        if isinstance(err, BEVLabError):
            return err
        seen.add(id(err))
        err = err.__cause__ or err.__context__
    return None


def _with_component(err: BEVLabError) -> BEVLabError:
    """``err`` with its field prefixed by the component that raised it (``data.init_args.``, ``model.``).

    Only a field that is one of the component's options (a name) is prefixed; a field of a file
    (``sample_data 'x': width``, ``scenes.scene-1.CAM_FRONT.samples``) is kept.
    """
    if err.field is not None and not err.field.isidentifier():
        return err
    if err.field is None and err.path is not None:
        return err
    prefix = None
    for frame, _ in traceback.walk_tb(err.__traceback__):
        owner = frame.f_locals.get("self")
        if isinstance(owner, L.LightningDataModule):
            prefix = "data"
        elif isinstance(owner, L.LightningModule):
            prefix = "model"
    if prefix is None:
        return err
    field = f"{prefix}.init_args.{err.field}" if err.field else prefix
    return type(err)(err.what, path=err.path, field=field, hint=err.hint)


LEARNING_RATE_KEYS = ("lr", "max_lr", "base_lr")


def _numbers_named(tree: Any, keys: Sequence[str], prefix: str = "") -> list[tuple[str, Any]]:
    """``(dotted option, value)`` of every entry of a nested config whose key is one of ``keys``."""
    found = []
    if isinstance(tree, dict):
        for key, value in tree.items():
            option = f"{prefix}.{key}" if prefix else str(key)
            if key in keys and value is not None and not isinstance(value, (dict, list)):
                found.append((option, value))
            else:
                found += _numbers_named(value, keys, option)
    elif isinstance(tree, list):
        for i, value in enumerate(tree):
            found += _numbers_named(value, keys, f"{prefix}[{i}]")
    return found


def resume_hint(trainer: L.Trainer, subcommand: str, argv: Sequence[str]) -> str:
    """What an interrupted ``subcommand`` tells the user.

    For ``fit``: the last checkpoint written and the command line that resumes from it.

    Args:
        trainer: the interrupted trainer (its epoch, step and checkpoint callbacks).
        subcommand: ``fit``, ``validate``, ``test`` or ``predict``.
        argv: the command line after the program name; ``--ckpt_path`` is replaced in the resume command.
    """
    import shlex

    where = f"stopped at epoch {trainer.current_epoch}, step {trainer.global_step}"
    if subcommand != "fit":
        return f"{subcommand} {where}; nothing was written; rerun the same command"
    written = []
    for callback in trainer.checkpoint_callbacks:
        for name in ("last_model_path", "best_model_path"):
            path = getattr(callback, name, "") or ""
            if path and Path(path).is_file() and path not in written:
                written.append(path)
    if not written:
        return (f"training {where} before its first checkpoint was written; rerun the same command to start "
                "again")  # fmt: skip
    last = max(written, key=lambda p: Path(p).stat().st_mtime)
    args, skip = [], False
    for arg in argv:
        if skip:
            skip = False
        elif arg == "--ckpt_path":
            skip = True
        elif not arg.startswith("--ckpt_path="):
            args.append(arg)
    command = shlex.join(["bevlab", *args, "--ckpt_path", last])
    return f"training {where}; the last checkpoint is {last}; resume with: {command}"


def run_lightning_cli(
    args: Sequence[str] | None, run: bool = True, cli_class: type[BEVLabCLI] = BEVLabCLI
) -> BEVLabCLI:
    """Run LightningCLI on ``args`` (``None``: ``sys.argv[1:]``).

    Explicit ``args`` (in-process calls) are shown to LightningCLI as the program's own command line, which is
    what it expects and what lands in the saved ``config.yaml``. ``cli_class``: a subclass of
    :class:`BEVLabCLI` for commands that build the components differently (``bevlab ceiling``). The config
    files it names are read first (:func:`~bevlab.cli.parsing.check_config_files`): a missing or malformed one
    is a :class:`~bevlab.errors.ConfigError` naming the file and line.
    """
    check_config_files(list(sys.argv[1:] if args is None else args))
    saved = sys.argv
    if args is not None:
        sys.argv = ["bevlab", *args]
    try:
        return cli_class(
            model_class=None,
            datamodule_class=BEVDataModule,
            subclass_mode_model=True,
            subclass_mode_data=True,
            save_config_callback=BEVLabSaveConfig,
            save_config_kwargs={"overwrite": True},
            parser_class=BEVLabArgumentParser,
            parser_kwargs={"prog": "bevlab", "default_env": True, "env_prefix": "BEVLAB"},
            run=run,
        )
    finally:
        sys.argv = saved
