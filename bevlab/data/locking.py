"""One writer per output folder: ``bevlab prepare`` and ``bevlab synth`` lock the folder they write.

Two runs into one folder would each merge the statistics and the manifest they read at their start, so the
second to finish would drop the first's scenes (a manifest listing one scene while the statistics count
two). The folder itself is locked (``flock`` on its descriptor: no lock file in the dataset, released by the
kernel when the process ends, however it ends); a second run is refused with one line naming the folder.
Forked workers share their parent's lock.
"""

from __future__ import annotations

import contextlib
import errno
import functools
import inspect
import logging
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TypeVar

from bevlab.errors import WriteError, write_error

log = logging.getLogger("bevlab.data")
F = TypeVar("F", bound=Callable[..., Any])
_held: dict[str, int] = {}
"""Folders this process holds (a re-entrant call, e.g. a data module preparing its labels, keeps the lock)."""


@contextlib.contextmanager
def exclusive_folder(folder: str | Path, command: str) -> Iterator[Path]:
    """Create ``folder`` if needed and hold an exclusive lock on it while the context runs.

    Where the file system cannot lock (e.g. some network file systems) the folder is used unlocked, with a
    debug message. A re-entrant call from this process keeps the lock it holds.

    Raises:
        WriteError: ``folder`` is not a folder, or another process (running ``command``) holds it.
    """
    import fcntl

    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise WriteError("exists and is not a folder", path=folder, field="--out",
                         hint="choose another --out (a folder)")  # fmt: skip
    try:
        folder.mkdir(parents=True, exist_ok=True)
        key = str(folder.resolve())
        if key in _held:
            fd = None
        else:
            fd = os.open(folder, os.O_RDONLY)
    except OSError as err:
        raise write_error(folder, err, rerun="rerun the same command") from err
    if fd is None:
        yield folder
        return
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            if err.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                log.debug("cannot lock %s (%s): writing it unlocked", folder, err)
            else:
                raise WriteError(
                    f"another process ({command}) is writing into this folder",
                    path=folder,
                    field="--out",
                    hint="wait for it to finish and rerun this command (it resumes and merges), or choose "
                    "another --out; run one command per folder (its --workers option parallelises)",
                ) from None
        _held[key] = fd
        yield folder
    finally:
        _held.pop(key, None)
        os.close(fd)


def locked_output(parameter: str, command: str) -> Callable[[F], F]:
    """Decorate a function that writes into the folder given as its argument ``parameter``.

    The folder is held with :func:`exclusive_folder` (``command`` names the writer in its error) while the
    function runs.
    """

    def decorate(fn: F) -> F:
        signature = inspect.signature(fn)

        @functools.wraps(fn)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            folder = signature.bind(*args, **kwargs).arguments[parameter]
            with exclusive_folder(folder, command):
                return fn(*args, **kwargs)

        return wrapper  # type: ignore[return-value]

    return decorate


__all__ = ["exclusive_folder", "locked_output"]
