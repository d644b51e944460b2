"""bevlab's data home: the one folder where datasets, label folders and the built-in synthetic worlds live.

The rule for every data path bevlab takes (``dataroot``, ``root`` and ``labels`` of the data modules in
configs and in Python, ``--out`` of ``bevlab synth``, ``--dataroot``, ``--root`` and ``--out`` of
``bevlab prepare``):

- an absolute path (or one starting with ``~``) is used as it is;
- a relative path starting with ``./`` or ``../`` is relative to the current working directory;
- any other relative path lives in the data home: ``$BEVLAB_DATA`` when set, else the user's cache folder
  (``platformdirs.user_cache_dir("bevlab")``, e.g. ``~/.cache/bevlab`` on Linux).

So ``dataroot: synthetic`` is the same folder whatever directory a run starts in, and the built-in world is
generated once per machine, not once per working directory. See docs/data.md.
"""

from __future__ import annotations

import os
from pathlib import Path

DATA_HOME_ENV = "BEVLAB_DATA"
"""The environment variable that sets the data home."""


def data_home() -> Path:
    """The data home (absolute): ``$BEVLAB_DATA``, else ``platformdirs.user_cache_dir("bevlab")``."""
    value = os.environ.get(DATA_HOME_ENV)
    if value:
        return Path(value).expanduser().absolute()
    from platformdirs import user_cache_dir

    return Path(user_cache_dir("bevlab")).absolute()


def is_cwd_relative(path: str | os.PathLike) -> bool:
    """True for a relative path written as ``./x``, ``../x``, ``.`` or ``..``.

    Such a path is relative to the working directory by the rule above. Only the text tells: ``Path("./x")``
    is already ``x``.
    """
    text = os.fspath(path)
    seps = (os.sep, os.altsep) if os.altsep else (os.sep,)
    return text in (".", "..") or any(text.startswith(f"{dots}{sep}") for dots in (".", "..") for sep in seps)


def data_path(path: str | os.PathLike) -> Path:
    """The absolute path of a data path by bevlab's rule (module docstring).

    Absolute or ``~`` as it is, ``./``/``../`` under the working directory, anything else under
    :func:`data_home`.
    """
    expanded = Path(os.fspath(path)).expanduser()
    if expanded.is_absolute():
        return expanded
    if is_cwd_relative(path):
        return Path.cwd() / expanded
    return data_home() / expanded


def not_in_data_home(text: str | os.PathLike, resolved: Path, field: str) -> None:
    """Refuse a relative data path that is in the working directory but not in the data home.

    bevlab looked in the working directory before it had a data home; the error says how to use that folder.

    Args:
        text: the option's value, as written.
        resolved: ``text`` resolved by :func:`data_path`.
        field: the option's name (for the error).

    Raises:
        DataError: ``resolved`` does not exist but ``text`` does, relative to the working directory.
    """
    from bevlab.errors import DataError

    raw = os.fspath(text)
    if not raw or resolved.exists() or Path(raw).expanduser().is_absolute() or is_cwd_relative(raw):
        return
    if Path(raw).exists():
        raise DataError(
            f"does not exist in the data home ({data_home()}, set by ${DATA_HOME_ENV})",
            path=resolved,
            field=field,
            hint=f"relative data paths are in the data home, not in the working directory: write "
            f"'./{raw}' (or an absolute path) to use the folder {raw} here, or move it into the data home",
        )


def data_lock(folder: str | os.PathLike, timeout: float = -1):
    """An inter-process lock held while bevlab makes ``folder`` on first use.

    A ``filelock.FileLock`` on ``.<name>.lock`` next to ``folder`` (whose parent it creates), so that runs
    started at the same time on one data home do not write it twice; ``timeout`` in seconds, -1: wait.
    """
    from filelock import FileLock

    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    return FileLock(str(folder.parent / f".{folder.name}.lock"), timeout=timeout)


__all__ = ["DATA_HOME_ENV", "data_home", "data_lock", "data_path", "is_cwd_relative", "not_in_data_home"]
