"""Shipped config files by name: bevlab's own (``quickstart``) and the overlays of plugins (``PACKAGE:NAME``).

bevlab's configs live in the repository's top-level ``configs/`` folder; ``bevlab/configs`` is a link to it,
so the wheel ships them as package data (``bevlab/configs/...``) and a clone, an editable install and an
installed wheel all find them at the same place. A plugin ships its overlays in its package, in a ``configs``
folder (docs/extending.md). Wherever a config file is expected (``--config`` of ``bevlab fit`` and the other
Lightning commands, ``bevlab ablate --grid`` and ``--overlay``, the files of a grid, :func:`~bevlab.testing.
fit_steps`), a value that is not an existing file may name a shipped config instead:

- ``quickstart``, ``data/warped_world``, ``ablations/static_cpu.yaml``: bevlab's (``bevlab:quickstart`` too);
- ``bevlab_attention_aggregator:attention``: ``attention.yaml`` in the configs folder of the importable
  package ``bevlab_attention_aggregator``.

A file of that name in the working directory wins. Names resolve to the real file, so relative references
between configs (a grid's ``base: [../base.yaml]``) hold in the clone and in the installed wheel alike.
``bevlab configs`` lists them and copies them out.
"""

from __future__ import annotations

import copy
import importlib.util
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

import yaml

PACKAGE = "bevlab"
FOLDER = "configs"
SUFFIXES = (".yaml", ".yml")
CONFIG_OPTIONS = ("--config", "-c")
"""The options of the Lightning commands whose values :func:`resolve_config_args` resolves."""


@dataclass(frozen=True)
class ShippedConfig:
    """A config file shipped by bevlab or a plugin, as ``bevlab configs`` lists it."""

    name: str
    """What ``--config`` takes: ``quickstart``, ``bevlab_attention_aggregator:attention``."""
    path: Path
    """The file."""
    package: str
    """The importable package that ships it."""
    kind: str
    """``config``, ``grid`` (an ablation grid, for ``bevlab ablate --grid``) or ``sweeps`` (a sweep list)."""
    description: str
    """Its first comment line (a grid's title when it has no comment)."""


def config_dir(package: str = PACKAGE) -> Path | None:
    """The folder of ``package``'s shipped configs, or None when the package is not installed or has none.

    That is ``<package>/configs`` (an installed wheel; in bevlab's clone a link to the top-level
    ``configs/``), else, in a source checkout (a ``pyproject.toml`` next to the package), the ``configs/``
    folder beside the package (bevlab's clone where the link is a plain file: a checkout without symbolic
    links).
    """
    try:
        spec = importlib.util.find_spec(package)
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.submodule_search_locations:
        return None
    for location in spec.submodule_search_locations:
        here = Path(location)
        if (here / FOLDER).is_dir():
            return here / FOLDER
        if (here.parent / "pyproject.toml").is_file() and (here.parent / FOLDER).is_dir():
            return here.parent / FOLDER
    return None


def _split(name: str) -> tuple[str, str] | None:
    """``"pkg:rel"`` -> ``("pkg", "rel")``, ``"rel"`` -> ``("bevlab", "rel")``; None for a non-name.

    Not a name: an absolute path, ``..``, an empty part, a package that is not a dotted identifier.
    """
    package, sep, rest = name.partition(":")
    if not sep:
        package, rest = PACKAGE, name
    if not rest or not all(part.isidentifier() for part in package.split(".")):
        return None
    rel = PurePosixPath(rest.replace("\\", "/"))
    if rel.is_absolute() or ".." in rel.parts:
        return None
    return package, rel.as_posix()


def find_config(name: str) -> Path | None:
    """The shipped config that ``name`` names (see the module's docstring), or None."""
    parts = _split(str(name))
    if parts is None:
        return None
    package, rel = parts
    root = config_dir(package)
    if root is None:
        return None
    for candidate in (root / rel, *(root / f"{rel}{suffix}" for suffix in SUFFIXES)):
        if candidate.is_file():
            return candidate
    return None


def resolve_config(value: str | Path) -> str:
    """The file a config option should read for ``value``.

    That is ``value`` itself when it is an existing file (or not a string), else the path of the shipped
    config it names, else ``value`` unchanged (then the caller's own error names it).
    """
    text = str(value)
    if Path(text).exists():
        return text
    found = find_config(text)
    return str(found) if found is not None else text


def resolve_config_args(args: Sequence[str]) -> list[str]:
    """A Lightning command line with every ``--config``/``-c`` value resolved by :func:`resolve_config`."""
    out = list(args)
    for i, arg in enumerate(out):
        if arg in CONFIG_OPTIONS and i + 1 < len(out):
            out[i + 1] = resolve_config(out[i + 1])
        elif arg.startswith("--config="):
            out[i] = "--config=" + resolve_config(arg.split("=", 1)[1])
    return out


def suggestion(value: str) -> str | None:
    """The name of the shipped config that a config path which does not exist likely means, else None.

    E.g. ``configs/quickstart.yaml`` outside a clone -> ``quickstart``.
    """
    path = PurePosixPath(str(value).replace("\\", "/"))
    for start in range(len(path.parts)):
        name = PurePosixPath(*path.parts[start:]).as_posix()
        if find_config(name) is not None:
            return name.removesuffix(".yaml")
    return None


def unresolved_hint(value: str) -> str | None:
    """Advice for a ``--config`` value that is neither a file nor a shipped config, or None.

    The advice is the shipped name a missing path likely means, or why ``PACKAGE:NAME`` did not resolve (for
    the CLI's one-line error).
    """
    name = suggestion(value)
    if name is not None:
        return f"a shipped config is called {name!r}: pass --config {name} ('bevlab configs' lists them)"
    parts = _split(str(value))
    if parts is None or ":" not in str(value):
        return None
    package, rel = parts
    if config_dir(package) is None:
        return f"no installed package {package!r} ships configs (pip install it; 'bevlab configs' lists them)"
    return f"the package {package!r} ships no config {rel!r} ('bevlab configs' lists them)"


# listing
def plugin_packages() -> list[str]:
    """The top-level packages of the loaded ``bevlab.plugins`` entry points (where plugin overlays live)."""
    from bevlab.plugins import load_plugins

    modules = [p.module for p in load_plugins().values() if p.error is None]
    return list(dict.fromkeys(m.split(":")[0].split(".")[0] for m in modules))


def _describe(path: Path) -> tuple[str, str]:
    """``(kind, description)`` of a config file."""
    text = path.read_text()
    comment = next((ln.lstrip("#").strip() for ln in text.splitlines() if ln.startswith("#")), "")
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError:
        return "config", comment
    if isinstance(data, list):
        return "sweeps", comment
    if isinstance(data, dict) and ("rows" in data or "axes" in data):
        return "grid", comment or str(data.get("title") or "")
    return "config", comment


def shipped_configs(packages: Iterable[str] | None = None) -> list[ShippedConfig]:
    """Every shipped config of ``packages`` (default: bevlab's, then those of the loaded plugins), by name."""
    found = []
    for package in [PACKAGE, *plugin_packages()] if packages is None else packages:
        root = config_dir(package)
        if root is None:
            continue
        for path in sorted(p for suffix in SUFFIXES for p in root.rglob(f"*{suffix}")):
            rel = path.relative_to(root).with_suffix("").as_posix()
            kind, description = _describe(path)
            name = rel if package == PACKAGE else f"{package}:{rel}"
            found.append(ShippedConfig(name, path, package, kind, description))
    return found


def deep_merge(base: dict, update: dict) -> dict:
    """``update`` over ``base``, recursively for mappings (lists and values are replaced); copies.

    How a config fragment (an overlay, a command-line option) composes with the config under it.
    """
    out = copy.deepcopy(base)
    for key, value in update.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def copy_configs(dest: str | Path, names: Sequence[str] = (), *, overwrite: bool = False) -> list[Path]:
    """Copy shipped configs into ``dest``, keeping their layout (so that a grid's relative references hold).

    Without ``names``, every one of bevlab's (``dest`` then is a copy of the repository's ``configs/``); a
    plugin's config goes to ``dest/<package>/``. Existing files are refused unless ``overwrite``; nothing is
    written when one name is unknown or one file exists. Returns the files written.
    """
    from bevlab.errors import ConfigError, write_error
    from bevlab.io import atomic_write_bytes

    dest = Path(dest)
    if names:
        chosen = []
        for name in names:
            path = find_config(name)
            if path is None:
                raise ConfigError(
                    f"no shipped config is called {name!r}", hint="'bevlab configs' lists their names"
                )
            package = (_split(name) or (PACKAGE, ""))[0]
            chosen.append((path, package))
    else:
        chosen = [(c.path, c.package) for c in shipped_configs([PACKAGE])]
    targets = []
    for path, package in chosen:
        rel = path.relative_to(config_dir(package))
        targets.append((path, dest / rel if package == PACKAGE else dest / package / rel))
    existing = [str(t) for _, t in targets if t.exists()]
    if existing and not overwrite:
        raise ConfigError(
            f"{len(existing)} file(s) exist already, e.g. {existing[0]}; nothing was copied",
            hint="pass --overwrite to replace them, or copy to another folder with --to",
        )
    for source, target in targets:
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise write_error(target.parent, err, rerun="copy again") from err
        atomic_write_bytes(target, source.read_bytes())
    return [t for _, t in targets]


__all__ = [
    "ShippedConfig",
    "config_dir",
    "copy_configs",
    "deep_merge",
    "find_config",
    "plugin_packages",
    "resolve_config",
    "resolve_config_args",
    "shipped_configs",
    "suggestion",
    "unresolved_hint",
]
