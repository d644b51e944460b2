"""The ``bevlab`` command: Lightning's fit/validate/test/predict plus bevlab's own commands.

``main()`` dispatches: bevlab's commands (``COMMANDS``) run their own parsers; everything else goes to
:class:`bevlab.cli.lightning.BEVLabCLI` (LightningCLI). The ``bevlab.plugins`` entry points are loaded for the
Lightning commands and the commands in ``PLUGIN_COMMANDS`` only (a plugin imports torch; ``bevlab synth
--help`` need not), before parsing.

Every user error (a :class:`bevlab.errors.BEVLabError`, an ``OSError`` about a file, a command-line or config
mistake) ends the command with one line ``bevlab: error: ...`` on stderr and exit code 2; Ctrl-C with one line
``bevlab: interrupted: ...`` and exit code 130. ``BEVLAB_DEBUG=1`` prints the traceback too.
"""

from __future__ import annotations

import contextlib
import gc
import importlib
import logging
import os
import sys
import traceback
from collections.abc import Iterator, Sequence

LIGHTNING_COMMANDS: dict[str, str] = {
    "fit": "train a model, validating on the val split (e.g. bevlab fit --config configs/quickstart.yaml)",
    "validate": "score a checkpoint on the val split (pass the run's config.yaml and --ckpt_path)",
    "test": "score a checkpoint on the test split (val where the data has none) and print the IoU table",
    "predict": "predict the test split and write the predictions (see configs/predict.yaml)",
}

COMMANDS: dict[str, tuple[str, str]] = {
    "ablate": ("bevlab.cli.ablate", "train and test an ablation grid, write the paper's tables"),
    "ceiling": ("bevlab.cli.ceiling", "oracle ceilings of a setting: the best IoU each row family can reach"),
    "configs": ("bevlab.cli.configs", "the shipped configs by name (--config quickstart): list, print, copy"),
    "plugins": ("bevlab.cli.plugins", "list every resolvable component per extension point and its package"),
    "prepare": ("bevlab.cli.prepare", "generate the BEV label folders of a dataset (e.g. prepare nuscenes)"),
    "synth": ("bevlab.cli.synth", "generate the synthetic world as a nuScenes or Argoverse 2 dataset"),
    "viz": ("bevlab.cli.viz", "pictures and videos of a checkpoint's predictions (batch clips or --stream)"),
}
"""bevlab's own commands: name -> (module with ``main(argv) -> int``, one-line help)."""

PLUGIN_COMMANDS: tuple[str, ...] = ("plugins", "ceiling")
"""bevlab's commands that load the plugins before parsing (the Lightning commands always do; ``viz`` loads
them once it reads a checkpoint)."""

DEBUG_ENV = "BEVLAB_DEBUG"
"""Set to 1 to print the traceback of a user error (and jsonargparse's full message) as well."""
EXIT_USER_ERROR = 2
EXIT_INTERRUPTED = 130


class _StderrHandler(logging.StreamHandler):
    """Writes to whatever ``sys.stderr`` is at the time (it may be replaced, e.g. under pytest)."""

    def emit(self, record: logging.LogRecord) -> None:
        self.stream = sys.stderr
        super().emit(record)


class _Formatter(logging.Formatter):
    """``bevlab: error: ...``, ``bevlab: warning: ...``: the prefix of every line bevlab prints."""

    def format(self, record: logging.LogRecord) -> str:
        return f"bevlab: {record.levelname.lower()}: {record.getMessage()}"


def debug_enabled() -> bool:
    """Whether ``BEVLAB_DEBUG`` asks for tracebacks of user errors."""
    return os.environ.get(DEBUG_ENV, "").strip().lower() not in ("", "0", "false", "no")


def _setup_logging() -> None:
    handler = _StderrHandler()
    handler.setFormatter(_Formatter())
    logger = logging.getLogger("bevlab")
    if not logger.handlers:
        logger.addHandler(handler)
        logger.setLevel(logging.INFO)
        logger.propagate = False


def _overview() -> str:
    from bevlab import __version__

    width = max(len(n) for n in [*LIGHTNING_COMMANDS, *COMMANDS]) + 2
    lines = [
        f"usage: bevlab <command> [options]        (bevlab {__version__})",
        "",
        "Bird's-eye-view semantic segmentation of road scenes from the video of one onboard camera.",
        "",
        "training and evaluation (LightningCLI; compose configs with several --config files):",
        *(f"  {n:<{width}}{h}" for n, h in LIGHTNING_COMMANDS.items()),
        "",
        "bevlab commands:",
        *(f"  {n:<{width}}{h}" for n, (_, h) in COMMANDS.items()),
        "",
        "Run 'bevlab <command> --help' for the options of a command.",
        "Environment: BEVLAB_NO_PLUGINS=1 skips third-party plugins; BEVLAB_DEBUG=1 prints tracebacks of",
        "errors too; options of fit/validate/test/predict also read BEVLAB_<COMMAND>__<OPTION> variables",
        "(e.g. BEVLAB_FIT__TRAINER__MAX_EPOCHS=3).",
    ]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``bevlab`` console script and ``python -m bevlab``."""
    args = list(sys.argv[1:] if argv is None else argv)
    _setup_logging()
    if not args or args[0] in ("-h", "--help", "help"):
        print(_overview())
        return 0
    if args[0] == "--version":
        from bevlab import __version__

        print(__version__)
        return 0

    from bevlab.errors import BEVLabError, os_error, user_message

    try:
        return _dispatch(args, in_process=argv is not None)
    except BEVLabError as err:  # the user's data, options or disk: the message says where and what to do
        return fail(user_message(err), err)
    except OSError as err:
        if err.filename is None:  # not about a file the user gave: a bug, keep the traceback
            raise
        return fail(user_message(os_error(err)), err)
    except KeyboardInterrupt as err:
        _debug_traceback(err)
        text = str(err) or "every file written so far is complete; rerun the same command to resume"
        print(f"bevlab: interrupted: {text}", file=sys.stderr)
        return EXIT_INTERRUPTED


def fail(message: str, err: BaseException | None = None) -> int:
    """Print ``bevlab: error: <message>`` on one line and return the exit code of user errors (2).

    Args:
        message: what went wrong and what to do (whitespace, newlines included, is collapsed).
        err: the error behind it; with ``BEVLAB_DEBUG=1`` its traceback is printed first.
    """
    if err is not None:
        _debug_traceback(err)
    print(f"bevlab: error: {' '.join(message.split())}", file=sys.stderr)
    return EXIT_USER_ERROR


def _debug_traceback(err: BaseException) -> None:
    if debug_enabled():
        traceback.print_exception(err, file=sys.stderr)


@contextlib.contextmanager
def _imports_without_collections(enabled: bool = True) -> Iterator[None]:
    """Pause the cyclic garbage collector while the block imports, then freeze what it imported.

    Importing torch, Lightning and torchmetrics leaves about 750,000 long-lived objects; every full collection
    scans them all: during the imports, while jsonargparse builds the parsers, and once more at exit. Frozen
    (:func:`gc.freeze`), they are left out of every later collection: about a quarter of the CPU time of
    ``bevlab fit --help`` (benchmarks/startup.py), and fork-started data-loader workers share those pages
    with the parent instead of copying them. The cyclic garbage the imports leave (about 13,000 objects,
    8 MB) stays allocated. A no-op when ``enabled`` is false or the collector is already off.

    Args:
        enabled: pause and freeze; false for in-process calls of :func:`main`, whose caller's objects are
            left alone.
    """
    if not enabled or not gc.isenabled():
        yield
        return
    gc.disable()
    try:
        yield
    finally:
        gc.freeze()
        gc.enable()


def _dispatch(args: list[str], in_process: bool) -> int:
    command = args[0]
    if command in COMMANDS:
        with _imports_without_collections(enabled=not in_process and command in PLUGIN_COMMANDS):
            if command in PLUGIN_COMMANDS:
                from bevlab.plugins import load_plugins

                load_plugins()
            module = importlib.import_module(COMMANDS[command][0])
        return int(module.main(args[1:]) or 0)
    if command in LIGHTNING_COMMANDS or command.startswith("-"):
        from bevlab.cli.parsing import check_config_files
        from bevlab.plugins import load_builtins, load_plugins

        check_config_files(args)  # before seconds of imports: a typo in a file costs one line at once
        with _imports_without_collections(enabled=not in_process):
            load_plugins()
            load_builtins()
            from bevlab.cli.lightning import run_lightning_cli

        # LightningCLI reads sys.argv itself when bevlab runs as a program
        run_lightning_cli(args if in_process else None)
        return 0
    known = ", ".join([*LIGHTNING_COMMANDS, *COMMANDS])
    return fail(f"unknown command {command!r}; commands are: {known}. See 'bevlab --help'.")
