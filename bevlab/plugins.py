"""Plugin discovery through the ``bevlab.plugins`` entry-point group.

A third-party package declares, in its ``pyproject.toml``::

    [project.entry-points."bevlab.plugins"]
    my_aggregators = "my_package.aggregators"

``bevlab.cli.main()`` imports every such module before parsing a Lightning command (``fit``, ``validate``,
``test``, ``predict``) or ``bevlab plugins`` (``bevlab viz``: once it reads a checkpoint; the other commands
do not need plugins and start faster without them), so the classes they define (subclasses of
the extension points in :mod:`bevlab.models.base` and :class:`bevlab.data.BEVDataModule`) resolve by their
short name in YAML ``class_path`` and appear in ``--help``. Nothing else is needed: jsonargparse finds
subclasses of the typed constructor arguments once their modules are imported.

A plugin that fails to import (any exception, ``sys.exit`` or ``KeyboardInterrupt`` included) is skipped with
a one-line warning naming it and its error. Set ``BEVLAB_NO_PLUGINS=1`` to load none.
"""

from __future__ import annotations

import difflib
import functools
import importlib
import inspect
import logging
import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib.metadata import entry_points, packages_distributions

ENTRY_POINT_GROUP = "bevlab.plugins"
DISABLE_ENV = "BEVLAB_NO_PLUGINS"

BUILTIN_MODULES: tuple[str, ...] = (
    "bevlab.models",
    "bevlab.data",
    "bevlab.data.nuscenes",
    "bevlab.data.argoverse2",
    "bevlab.tasks",
)
"""Modules that define bevlab's own components; imported so that their classes resolve by short name."""

log = logging.getLogger("bevlab.plugins")


@dataclass(frozen=True)
class LoadedPlugin:
    """One entry point of the ``bevlab.plugins`` group and whether its module imported."""

    name: str
    """Entry-point name."""
    module: str
    """The module it points to."""
    distribution: str
    """The distribution (pip package) that declared it."""
    error: str | None = None
    """``"ExceptionType: message"`` when importing failed."""


@dataclass(frozen=True)
class ComponentInfo:
    """A concrete class that resolves for an extension point, as ``bevlab plugins`` lists it."""

    name: str
    """Short class name (what YAML may use when unambiguous)."""
    class_path: str
    """Full import path."""
    origin: str
    """Distribution that provides it (``bevlab`` for built-ins)."""
    ambiguous: bool = False
    """Another resolvable class of the same extension point has the same short name: use the full path."""


_loaded: dict[str, LoadedPlugin] | None = None


def plugins_disabled() -> bool:
    """Whether ``BEVLAB_NO_PLUGINS`` is set to a true value (anything but empty, 0, false, no)."""
    return os.environ.get(DISABLE_ENV, "").strip().lower() not in ("", "0", "false", "no")


def load_builtins() -> None:
    """Import bevlab's own component modules."""
    for module in BUILTIN_MODULES:
        importlib.import_module(module)


def load_plugins(reload: bool = False) -> dict[str, LoadedPlugin]:
    """Import every module of the ``bevlab.plugins`` entry-point group once; fail soft.

    Returns the plugins by entry-point name (failed ones carry ``error``). Respects ``BEVLAB_NO_PLUGINS``.
    """
    global _loaded
    if _loaded is not None and not reload:
        return _loaded
    loaded: dict[str, LoadedPlugin] = {}
    if not plugins_disabled():
        for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
            dist = ep.dist.name if ep.dist is not None else "?"
            try:
                ep.load()
            except (Exception, SystemExit, KeyboardInterrupt) as err:  # noqa: BLE001 - never stop bevlab
                message = _failure(err)
                log.warning(
                    "plugin %r (%s, module %s) failed to load and was skipped: %s",
                    ep.name,
                    dist,
                    ep.value,
                    message,
                )
                loaded[ep.name] = LoadedPlugin(ep.name, ep.value, dist, message)
            else:
                loaded[ep.name] = LoadedPlugin(ep.name, ep.value, dist)
    _loaded = loaded
    return loaded


def _failure(err: BaseException) -> str:
    """``"ExceptionType: first line"`` of a plugin's import failure.

    ``sys.exit`` and ``KeyboardInterrupt`` at import are included: a plugin must not end bevlab.
    """
    if isinstance(err, SystemExit):
        return f"SystemExit: the plugin called sys.exit({err.code!r}) while being imported"
    lines = [line.strip() for line in str(err).splitlines() if line.strip()]
    text = lines[0] if lines else "raised while the plugin was imported"
    return f"{type(err).__name__}: {text}"


def extension_points() -> dict[str, type]:
    """Every extension point by the name ``bevlab plugins`` shows."""
    from bevlab.models.base import EXTENSION_POINTS

    points = dict(EXTENSION_POINTS)
    try:
        from bevlab.data.base import BEVDataModule
    except ModuleNotFoundError:
        pass
    else:
        points["data modules"] = BEVDataModule
    return points


@functools.lru_cache(maxsize=1)
def _packages_distributions() -> Mapping[str, list[str]]:
    return packages_distributions()  # scans every installed distribution: once per process


def _origin(cls: type, plugin_modules: dict[str, str]) -> str:
    module = cls.__module__
    for plugin_module, dist in plugin_modules.items():
        if module == plugin_module or module.startswith(plugin_module.rsplit(".", 1)[0] + "."):
            return dist
    top = module.split(".", 1)[0]
    dists = _packages_distributions().get(top)
    return dists[0] if dists else top


def _subclasses(base: type) -> list[type]:
    seen: list[type] = []

    def walk(cls: type) -> None:
        for sub in cls.__subclasses__():
            if sub in seen:
                continue
            seen.append(sub)
            walk(sub)

    walk(base)
    return [
        c
        for c in seen
        if not inspect.isabstract(c)
        and "<locals>" not in c.__qualname__
        and not c.__name__.startswith("_")
        # what an import of its path gives now (drops stale copies of re-imported modules)
        and getattr(sys.modules.get(c.__module__), c.__qualname__, None) is c
    ]


def components_of(base: type) -> list[ComponentInfo]:
    """The concrete classes that resolve as ``base`` (built-ins first), with their origin package."""
    load_builtins()
    plugins = load_plugins()
    plugin_modules = {p.module: p.distribution for p in plugins.values() if p.error is None}
    classes = _subclasses(base)
    names = [c.__name__ for c in classes]
    infos = [
        ComponentInfo(
            name=c.__name__,
            class_path=f"{c.__module__}.{c.__qualname__}",
            origin=_origin(c, plugin_modules),
            ambiguous=names.count(c.__name__) > 1,
        )
        for c in classes
    ]
    return sorted(infos, key=lambda i: (i.origin != "bevlab", i.name, i.class_path))


def resolvable_classes() -> dict[str, list[ComponentInfo]]:
    """The concrete classes that resolve for every extension point, with their origin package."""
    return {point: components_of(base) for point, base in extension_points().items()}


def close_matches(value: str, components: Sequence[ComponentInfo], n: int = 3) -> list[ComponentInfo]:
    """The components whose short name or class path is closest to ``value`` (``difflib``, best first)."""
    short = value.rsplit(".", 1)[-1]
    by_key: dict[str, ComponentInfo] = {}
    for info in components:
        by_key.setdefault(info.name.lower(), info)
        by_key.setdefault(info.class_path.lower(), info)
    keys = difflib.get_close_matches(short.lower(), list(by_key), n=n, cutoff=0.6)
    keys += difflib.get_close_matches(value.lower(), list(by_key), n=n, cutoff=0.6)
    found = list(dict.fromkeys(by_key[k] for k in keys))
    similarity = lambda i: difflib.SequenceMatcher(None, short.lower(), i.name.lower()).ratio()  # noqa: E731
    return sorted(found, key=similarity, reverse=True)[:n]
