"""``bevlab prepare <dataset>``: generate the BEV label folders of a dataset (see docs/labels.md).

Each dataset is one entry of ``DATASETS``: the library function that prepares it. Its options are that
function's parameters (``cameras`` -> ``--cameras``, ``progress`` -> ``--no-progress``), their help the
function's docstring; an error the function raises about a parameter is reported with the option's name.
Adding a dataset is one more entry.
"""

from __future__ import annotations

import collections.abc
import importlib
import inspect
import logging
import types
import typing
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from jsonargparse import ArgumentParser

from bevlab.cli.parsing import CommandParser
from bevlab.data.home import data_path

log = logging.getLogger("bevlab.prepare")
DATA_PATH_OPTIONS = ("dataroot", "root", "out")
"""Options holding data paths: relative ones are in the data home, as everywhere in bevlab."""
DATA_PATHS_HELP = (
    "Relative --dataroot, --root and --out are in bevlab's data home ($BEVLAB_DATA, default: the user's "
    "cache folder), as the data modules' paths; write ./DIR for the working directory."
)


@dataclass(frozen=True)
class Dataset:
    """One dataset of ``bevlab prepare``: its options are the parameters of ``function``."""

    help: str
    """One line for ``bevlab prepare --help``."""
    function: str
    """``module:name`` of the library function that prepares it (imported only when chosen)."""
    items: tuple[str, str]
    """What its report counts: scenes or logs, and camera keyframes or frames."""
    choices: Callable[[], dict[str, Sequence[str]]] = dict
    """Allowed values of some parameters (checked by the parser)."""
    notes: Callable[[], dict[str, str]] = dict
    """Text added to the help of some options."""

    def load(self) -> Callable[..., Any]:
        """The library function."""
        module, name = self.function.split(":")
        return getattr(importlib.import_module(module), name)


SKIP = ("grid",)
"""Parameters of the library functions that are not options (the grid is the protocol's)."""
NEGATED_HELP = {"progress": "hide the progress bar"}
"""The help of ``--no-NAME`` (the docstring says what the parameter does when on)."""


def option_name(parameter: str) -> str:
    """``--name`` of a parameter (``--no-progress`` for ``progress``, a flag that defaults to on)."""
    return f"--{parameter.replace('_', '-')}"


def _is_sequence(annotation: Any) -> bool:
    """``Sequence[str]``, ``list[str]``, optionally ``| None``."""
    union = typing.get_origin(annotation) in (typing.Union, types.UnionType)
    args = [a for a in typing.get_args(annotation) if a is not type(None)] if union else [annotation]
    return any(typing.get_origin(a) in (list, tuple, Sequence, collections.abc.Sequence) for a in args)


def add_function_options(parser: ArgumentParser, fn: Callable[..., Any], dataset: Dataset) -> dict[str, str]:
    """Add an option for every parameter of ``fn`` (but :data:`SKIP`), with its docstring's description.

    A parameter without default is required; a sequence takes several values (``--cameras A B``); a flag
    ``--NAME`` sets a parameter that defaults to ``False``, ``--no-NAME`` clears one that defaults to
    ``True``; an ``int`` is parsed as one. Returns the option of every parameter (for error messages).
    """
    import docstring_parser

    described = {p.arg_name: p.description for p in docstring_parser.parse(fn.__doc__ or "").params}
    hints = typing.get_type_hints(fn)
    choices, notes = dataset.choices(), dataset.notes()
    options = {}
    for name, param in inspect.signature(fn).parameters.items():
        if name in SKIP:
            continue
        text = " ".join(f"{described.get(name, name)} {notes.get(name, '')}".split())
        kind, default = hints.get(name), param.default
        if kind is bool:
            flag = option_name(name) if default is False else option_name(f"no_{name}")
            text = text if default is False else NEGATED_HELP.get(name, f"do not: {text}")
            action = "store_true" if default is False else "store_false"
            parser.add_argument(flag, dest=name, action=action, help=text)
            options[name] = flag
            continue
        kwargs: dict[str, Any] = {"help": text}
        if default is inspect.Parameter.empty:
            kwargs["required"] = True
        else:
            kwargs["default"] = list(default) if isinstance(default, tuple) else default
        if _is_sequence(kind):
            kwargs["nargs"] = "+"
        elif kind is int:
            kwargs["type"] = int
        if name in choices:
            kwargs["choices"] = list(choices[name])
        parser.add_argument(option_name(name), dest=name, **kwargs)
        options[name] = option_name(name)
    return options


def _nuscenes_notes() -> dict[str, str]:
    from bevlab.data.protocol import NUSCENES_CAMERAS

    return {"cameras": f"(any of {' '.join(NUSCENES_CAMERAS)})"}


def _argoverse2_choices() -> dict[str, Sequence[str]]:
    from bevlab.data.protocol import ARGOVERSE2_CAMERAS, ARGOVERSE2_SPLITS

    return {"split": ARGOVERSE2_SPLITS, "camera": ARGOVERSE2_CAMERAS}


def _log_report(report, scenes: str, frames: str) -> None:
    rate = report.written / report.seconds if report.seconds > 0 else 0.0
    log.info(
        "%s: %d %s, %d %s (%d written, %d kept) in %.1f s (%.1f written/s)",
        report.out,
        report.scenes,
        scenes,
        report.samples,
        frames,
        report.written,
        report.kept,
        report.seconds,
        rate,
    )
    for path in report.check_files:
        log.info("check render: %s", path)


DATASETS: dict[str, Dataset] = {
    "nuscenes": Dataset(
        "nuScenes labels (PON's 14 classes + bevlab's static file)",
        "bevlab.data.labels.nuscenes:prepare_nuscenes",
        ("scenes", "camera keyframes"),
        notes=_nuscenes_notes,
    ),
    "argoverse2": Dataset(
        "Argoverse 2 labels (PON's Argoverse classes + drivable area, crossings and lanes)",
        "bevlab.data.labels.argoverse2:prepare_argoverse2",
        ("logs", "camera frames"),
        choices=_argoverse2_choices,
    ),
}
"""Datasets of ``bevlab prepare``: name -> library function and help."""


def build_parser(chosen: str | None = None) -> tuple[ArgumentParser, dict[str, str]]:
    """The parser of ``bevlab prepare``, and the option of each parameter of the ``chosen`` dataset.

    Only the ``chosen`` dataset's library module is imported (its parser is built from the function's
    signature); the others' parsers are empty (``bevlab prepare --help`` shows only their one line).
    """
    parser = CommandParser(
        prog="bevlab prepare",
        description="Generate BEV label folders: one command, parallel, resumable, atomic writes, a manifest "
        "with version stamp and class statistics. See docs/labels.md. " + DATA_PATHS_HELP,
    )
    sub = parser.add_subcommands(dest="dataset")
    options: dict[str, str] = {}
    for name, dataset in DATASETS.items():
        p = CommandParser(prog=f"bevlab prepare {name}", description=f"{dataset.help}. {DATA_PATHS_HELP}")
        if name == chosen:
            options = add_function_options(p, dataset.load(), dataset)
        sub.add_subcommand(name, p, help=dataset.help)
    return parser, options


def main(argv: list[str]) -> int:
    """Run ``bevlab prepare <dataset>`` on ``argv``; returns the exit code.

    Errors are :class:`~bevlab.errors.BEVLabError` (printed by :func:`bevlab.cli.main`).
    """
    from bevlab.errors import BEVLabError, ConfigError, writable_folder

    chosen = next((a for a in argv if not a.startswith("-")), None)
    parser, options = build_parser(chosen if chosen in DATASETS else None)
    cfg = parser.parse_args(argv)
    name = cfg.dataset
    arguments = cfg[name].as_dict()
    for parameter in DATA_PATH_OPTIONS:  # bevlab's one rule for data paths (bevlab.data.home)
        if arguments.get(parameter):
            arguments[parameter] = str(data_path(arguments[parameter]))
    writable_folder(arguments["out"])
    try:
        report = DATASETS[name].load()(**arguments)
    except BEVLabError as err:  # the library names its parameter (``cameras``); the user typed ``--cameras``
        if err.field not in options:
            raise
        raise type(err)(err.what, path=err.path, field=options[err.field], hint=err.hint) from err
    except ValueError as err:  # other checks of the generators (plain ValueErrors)
        raise ConfigError(str(err)) from err
    _log_report(report, *DATASETS[name].items)
    return 0
