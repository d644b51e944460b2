"""A clear error for a ``class_path`` that no installed package provides.

jsonargparse reports an unknown class as a nested union error. When parsing fails, bevlab reads the configs
and options it was given (``--config`` files in order, then dotted options), follows the component options
from the model and data classes down through their constructor type hints, and reports every class path of an
extension point that does not resolve: the option, the file it came from and the closest classes that do
resolve (``difflib`` over :func:`bevlab.plugins.components_of`).
"""

from __future__ import annotations

import importlib
import inspect
import typing
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from bevlab.config_files import deep_merge
from bevlab.plugins import ComponentInfo, close_matches, components_of, extension_points

COMMAND_LINE = "the command line"


@dataclass(frozen=True)
class UnresolvedClass:
    """A ``class_path`` of the given configs that no installed class answers to, and where it came from."""

    option: str
    """Dotted option, e.g. ``model.init_args.aggregator``."""
    value: str
    """The class path or name as given."""
    source: str
    """The config file that set it last, or ``the command line``."""
    point: str
    """The extension point (``aggregators``, ``backbones``, ...), or the base class name."""
    matches: tuple[ComponentInfo, ...]
    """Close matches among the classes that resolve, best first."""
    available: tuple[ComponentInfo, ...]
    """Every class that resolves for that option."""
    ambiguous: bool = False
    """The value is a short name that several classes share (``matches`` are they): it resolves only as a
    full class path."""


# the given configs
def _record(sources: dict[tuple[str, ...], str], node: Any, path: tuple[str, ...], source: str) -> None:
    """Remember ``source`` for every leaf under ``path`` (keys without ``init_args``), most recent last."""
    if isinstance(node, dict):
        for key, value in node.items():
            _record(sources, value, path if key == "init_args" else (*path, str(key)), source)
    else:
        sources.pop(path, None)
        sources[path] = source


def _load(path: Path) -> Any:
    try:
        return yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError):
        return None


def given_config(args: Sequence[str], cwd: str | Path = ".") -> tuple[dict, dict[tuple[str, ...], str]]:
    """The configuration that a LightningCLI command line composes, and the source of every value.

    Args:
        args: the command line (``--config`` files and dotted options, merged in order).
        cwd: the folder it runs in (config paths are relative to it).

    Returns:
        The merged configuration, and the source (a config file or :data:`COMMAND_LINE`) of every value,
        keyed by the option path without ``init_args``.
    """
    cwd = Path(cwd)
    tree: dict = {}
    sources: dict[tuple[str, ...], str] = {}
    i = 0
    while i < len(args):
        arg = args[i]
        i += 1
        if not arg.startswith("-"):
            continue
        key, eq, value = arg.partition("=")
        if not eq:
            if i >= len(args) or args[i].startswith("-"):
                continue  # a flag
            value = args[i]
            i += 1
        key = key.lstrip("-")
        is_file = (cwd / value).is_file()
        if key in ("c", "config"):
            data, source = _load(cwd / value), value
        else:
            data, source = (_load(cwd / value), value) if is_file else (value, COMMAND_LINE)
            if isinstance(data, str):
                try:
                    data = yaml.safe_load(data)
                except yaml.YAMLError:
                    pass
            for k in reversed(key.split(".")):
                data = {k: data}
        if isinstance(data, dict):
            tree = deep_merge(tree, data)
            _record(sources, data, (), source)
    return tree, sources


# resolving classes
def _import(path: str) -> Any | None:
    """The object at a dotted path, or None when no module or attribute of that name exists."""
    parts = path.split(".")
    for cut in range(len(parts) - 1, 0, -1):
        module = ".".join(parts[:cut])
        try:
            obj: Any = importlib.import_module(module)
        except ModuleNotFoundError as err:
            if err.name and (module == err.name or module.startswith(err.name + ".")):
                continue
            return True  # a module that exists but fails to import: jsonargparse's message says why
        for attr in parts[cut:]:
            if not hasattr(obj, attr):
                return None
            obj = getattr(obj, attr)
        return obj
    return None


def _resolve(value: str, base: type) -> Any | None:
    if "." in value:
        return _import(value)
    return next((c for c in _all_subclasses(base) if c.__name__ == value), None)


def _same_name(value: str, base: type) -> tuple[ComponentInfo, ...]:
    """The resolvable classes of ``base`` whose short name is ``value`` (a short name only)."""
    if "." in value:
        return ()
    return tuple(i for i in components_of(base) if i.name == value)


def _all_subclasses(base: type) -> list[type]:
    out, todo = [], [base]
    while todo:
        for sub in todo.pop().__subclasses__():
            if sub not in out:
                out.append(sub)
                todo.append(sub)
    return out


def _component_base(hint: Any, bases: Sequence[type]) -> type | None:
    """The class a component option is typed with, when it is one of ``bases`` or a subclass of one.

    ``hint`` may be ``X``, ``X | None`` or ``Callable[..., X]`` (a factory); None for any other hint.
    """
    if isinstance(hint, type):
        return hint if any(issubclass(hint, b) for b in bases) else None
    for arg in reversed(typing.get_args(hint)):  # Callable[[args], X]: the return type is last
        for a in arg if isinstance(arg, list) else [arg]:
            found = _component_base(a, bases)
            if found is not None:
                return found
    return None


def _init_hints(cls: type) -> dict[str, Any]:
    try:
        return typing.get_type_hints(cls.__init__)
    except Exception:  # noqa: BLE001 - unresolvable annotations: no nested components to follow
        return {}


def _point_name(base: type) -> str:
    for name, point in extension_points().items():
        if issubclass(base, point):
            return name
    return base.__name__


def find_unresolved(
    args: Sequence[str], roots: dict[str, type], cwd: str | Path = "."
) -> list[UnresolvedClass]:
    """Every class path of a component option in ``args`` (run in ``cwd``) that does not resolve.

    ``roots`` maps the top-level options to their base classes (e.g. ``{"model": LightningModule, "data":
    BEVDataModule}``); components nested in them are found through the constructors' type hints.
    """
    tree, sources = given_config(args, cwd)
    bases = [*extension_points().values(), *roots.values()]
    found: list[UnresolvedClass] = []

    def walk(node: Any, base: type, path: tuple[str, ...]) -> None:
        value = node.get("class_path") if isinstance(node, dict) else node
        if not isinstance(value, str):
            return
        cls = _resolve(value, base)
        twins = _same_name(value, base) if cls is not None else ()
        if cls is None or len(twins) > 1:
            infos = tuple(components_of(base))
            plain = tuple(p for p in path if p != "init_args")
            keys = [k for k in ((*plain, "class_path"), plain) if k in sources]
            order = list(sources)
            source = sources[max(keys, key=order.index)] if keys else COMMAND_LINE
            found.append(
                UnresolvedClass(
                    ".".join(path),
                    value,
                    source,
                    _point_name(base),
                    twins if twins else tuple(close_matches(value, infos)),
                    infos,
                    ambiguous=bool(twins),
                )
            )
            return
        if not (isinstance(node, dict) and inspect.isclass(cls)):
            return
        params = {k: v for k, v in node.items() if k not in ("class_path", "init_args", "dict_kwargs")}
        params.update(node.get("init_args") or {})
        hints = _init_hints(cls)
        for name, sub in params.items():
            sub_base = _component_base(hints.get(name), bases)
            if sub_base is not None:
                walk(sub, sub_base, (*path, "init_args", name))

    for key, base in roots.items():
        if key in tree:
            walk(tree[key], base, (key,))
    return found


def _listing(infos: Sequence[ComponentInfo]) -> str:
    return ", ".join(f"{i.name if not i.ambiguous else i.class_path} ({i.origin})" for i in infos) or "(none)"


def format_unresolved(items: Sequence[UnresolvedClass], prog: str = "bevlab") -> str:
    """One paragraph per unresolved class: option, value, source, close matches or what resolves."""
    lines = []
    for u in items:
        if u.ambiguous:
            paths = " or ".join(f"{i.class_path} ({i.origin})" for i in u.matches)
            lines.append(
                f"{prog}: error: option {u.option}: use the full class_path {paths}: the short name "
                f"{u.value!r} (from {u.source}) is ambiguous, {len(u.matches)} installed classes have it."
            )
            continue
        lines.append(
            f"{prog}: error: option {u.option}: no installed package provides the class {u.value!r} "
            f"(from {u.source})."
        )
        if u.matches:
            lines.append(f"  Close matches among the {u.point}: {_listing(u.matches)}.")
        else:
            lines.append(f"  The {u.point} that resolve: {_listing(u.available)}.")
    if not all(u.ambiguous for u in items):
        lines.append(
            "  'bevlab plugins' lists every component that resolves; a class of another package resolves "
            "once that package is installed and declares a 'bevlab.plugins' entry point."
        )
    return "\n".join(lines) + "\n"
