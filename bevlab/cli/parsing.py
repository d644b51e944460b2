"""Command-line and config-file mistakes as one line ``bevlab: error: ...`` (exit code 2).

jsonargparse reports a parse error as the command's whole usage (50+ lines) and a nested, multi-line message;
:class:`OneLineErrors` prints the message condensed to one line instead, with the command whose ``--help``
lists the options. :func:`check_config_files` reads every config file of a command line before jsonargparse
does, so that a missing file, a YAML syntax error (a tab), an empty file or a list where options belong are
reported with the file, line and column.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from jsonargparse import ArgumentParser

from bevlab.errors import ConfigError

_NOISE = (
    re.compile(r"^Does not validate against any of the Union subtypes$"),
    re.compile(r"^Subtypes: "),
    re.compile(r"^Errors:$"),
    re.compile(r"^Given value type: "),
    re.compile(r"^Given value: NestedArg\("),
    re.compile(r"^- Expected a <class 'NoneType'>$"),
    re.compile(r"^- Expected a path but .* either not accessible or invalid$"),
)


def condense(message: str) -> str:
    """The multi-line parse error of jsonargparse as one line, without the union bookkeeping.

    What is kept is its substance: the key, what was expected, the value given.
    """
    parts = []
    for line in message.splitlines():
        line = line.strip()
        if not line or any(p.search(line) for p in _NOISE):
            continue
        parts.append(line[2:] if line.startswith("- ") else line)
    text = " ".join(parts)
    return re.sub(r":\s*:", ":", text).strip() or "cannot parse the command line"


def help_command(parser: ArgumentParser) -> str:
    """``bevlab fit`` for the parser of ``bevlab [options] fit``."""
    return " ".join(parser.prog.replace("[options]", " ").split())


class OneLineErrors:
    """Mixin for jsonargparse parsers: a parse error is one line and exit code 2.

    The line is ``bevlab: error: <message> ('bevlab X --help' lists the options)``; with ``BEVLAB_DEBUG=1``
    jsonargparse's full message follows.
    """

    exit_on_error: bool

    def error(self, message: str, ex: Exception | None = None):
        """Exit with the one-line message (or raise jsonargparse's error when the parser does not exit).

        Args:
            message: jsonargparse's message.
            ex: the exception behind it; a subcommand's parser on it names the command in the line.
        """
        if not self.exit_on_error:
            return super().error(message, ex)  # type: ignore[misc]  # raises ArgumentError
        from bevlab.cli import EXIT_USER_ERROR, debug_enabled

        parser = getattr(ex, "subcommand_parser", None) or self
        line = f"bevlab: error: {condense(message)} ('{help_command(parser)} --help' lists the options)"
        sys.stderr.write(line + "\n")
        if debug_enabled():
            sys.stderr.write(f"jsonargparse's message:\n{message}\n")
        raise SystemExit(EXIT_USER_ERROR)


class CommandParser(OneLineErrors, ArgumentParser):
    """The parser of bevlab's own commands (``prepare``, ``synth``, ``viz``, ``ablate``, ``plugins``).

    Its help is :class:`~bevlab.cli.help.HelpFormatter`'s (no misleading ``(default: ...)`` after flags).
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        """Create the parser: jsonargparse's ``ArgumentParser`` arguments, with bevlab's help formatter.

        Args:
            *args: passed on to ``ArgumentParser``.
            **kwargs: passed on to ``ArgumentParser`` (``formatter_class`` defaults to ``HelpFormatter``).
        """
        from bevlab.cli.help import HelpFormatter

        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)


# --------------------------------------------------------------------------------------------- config files
CONFIG_OPTIONS = ("-c", "--config")
MAPPING_SECTIONS = ("trainer",)
"""Top-level keys of a config that must be mappings (jsonargparse accepts a list there; Lightning fails)."""
COMPONENT_OPTIONS = ("--trainer", "--model", "--data", "--optimizer", "--lr_scheduler")
"""Options that also take a config file (LightningCLI: ``--trainer trainer.yaml``)."""


def config_files(args: Sequence[str]) -> list[tuple[str, str]]:
    """``(option, value)`` of every config file a LightningCLI command line names.

    Those are each ``--config`` (which must exist) and a component option whose value names a
    ``.yaml``/``.yml``/``.json`` file.
    """
    found = []
    for i, arg in enumerate(args):
        option, eq, value = arg.partition("=")
        if not eq:
            if i + 1 >= len(args):
                continue
            value = args[i + 1]
        if option in CONFIG_OPTIONS or (
            option in COMPONENT_OPTIONS and value.lower().endswith((".yaml", ".yml", ".json"))
        ):
            found.append((option, value))
    return found


def check_config_file(path: str | Path, option: str = "--config", cwd: str | Path | None = None) -> Any:
    """The content of a config file, checked to be a mapping of options.

    Args:
        path: the file, as given.
        option: the option that named it (``--config``, ``--trainer`` ...), for the message.
        cwd: the folder a relative ``path`` is relative to (None: the working directory).

    Raises:
        ConfigError: naming the file (and line, column) when it is missing, not a file, not valid YAML, empty
            or not a mapping of options.
    """
    import yaml

    shown = Path(path)
    full = shown if shown.is_absolute() or cwd is None else Path(cwd) / shown
    where = f" (relative to {Path(cwd or '.').absolute()})" if not shown.is_absolute() else ""
    if not full.exists():
        from bevlab.config_files import unresolved_hint

        hint = unresolved_hint(str(path)) or f"check the path{where}"
        raise ConfigError("no such file", path=shown, field=option, hint=hint)
    if not full.is_file():
        raise ConfigError("not a file (a folder?)", path=shown, field=option, hint="give a YAML config file")
    try:
        text = full.read_text()
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(
            f"cannot read it ({err})", path=shown, field=option, hint="give a YAML text file"
        ) from err
    try:
        content = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ConfigError(_yaml_problem(err, text), path=shown, field=option, hint=_yaml_hint(err)) from None
    if content is None:
        raise ConfigError(
            "the config file is empty", path=shown, field=option,
            hint="write options as a YAML mapping (e.g. 'trainer: {max_epochs: 3}') or leave the file out",
        )  # fmt: skip
    if not isinstance(content, dict):
        raise ConfigError(
            f"must be a mapping of options (key: value), got a {type(content).__name__}",
            path=shown, field=option, hint="e.g. 'trainer: {max_epochs: 3}' (see configs/quickstart.yaml)",
        )  # fmt: skip
    for key in MAPPING_SECTIONS:
        if content.get(key) is not None and not isinstance(content[key], dict):
            raise ConfigError(
                f"{key}: must be a mapping of options, got a {type(content[key]).__name__}", path=shown,
                field=option, hint=f"e.g. '{key}: {{max_epochs: 3}}'" if key == "trainer" else None,
            )  # fmt: skip
    return content


def _yaml_problem(err, text: str) -> str:
    mark = getattr(err, "problem_mark", None)
    problem = getattr(err, "problem", None) or str(err).splitlines()[0]
    if mark is None:
        return f"not valid YAML: {problem}"
    line = text.splitlines()[mark.line] if mark.line < len(text.splitlines()) else ""
    tab = "\t" in line[: mark.column + 1] or "'\\t'" in problem
    detail = "a tab character (YAML indents with spaces only)" if tab else problem
    return f"line {mark.line + 1}, column {mark.column + 1}: not valid YAML: {detail}"


def _yaml_hint(err) -> str:
    return "fix that line (indent with spaces; quote values holding ': ' or '#')"


def check_config_files(args: Sequence[str], cwd: str | Path | None = None) -> None:
    """:func:`check_config_file` for every config file of ``args`` (a LightningCLI command line)."""
    from bevlab.config_files import resolve_config_args

    for option, value in config_files(resolve_config_args(args)):  # shipped configs by name resolved
        if option in CONFIG_OPTIONS or (Path(cwd or ".") / value).is_file():
            check_config_file(value, option, cwd)


__all__ = ["CommandParser", "OneLineErrors", "check_config_file", "check_config_files", "condense"]
