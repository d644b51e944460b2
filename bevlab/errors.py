"""bevlab's errors a user can act on: each names where (file, option), what is wrong and what to do.

Every error of this family is a ``ValueError`` (code that catches ``ValueError`` keeps working) and is
printed by the ``bevlab`` command as one line ``bevlab: error: <message>`` without a traceback
(:func:`bevlab.cli.main`). Anything else that escapes is a bug and keeps its traceback. See
docs/reliability.md.
"""

from __future__ import annotations

import errno
from pathlib import Path


class BEVLabError(ValueError):
    """A problem with the user's data, configuration or disk, described for the user.

    Args:
        what: what is wrong (one sentence, no trailing full stop).
        path: the file or folder concerned.
        field: the option, table field or record concerned (``data.init_args.train_num_frames``,
            ``--ckpt_path``, ``ego_pose '<token>': translation``).
        hint: what to do about it (e.g. the ``bevlab prepare`` command to run).

    ``str(error)`` is ``"<path>: <field>: <what>; <hint>"`` with the parts that are given.
    """

    def __init__(
        self, what: str, *, path: str | Path | None = None, field: str | None = None, hint: str | None = None
    ) -> None:
        """Keep the parts; the exception's text is built from those given."""
        self.what, self.path, self.field, self.hint = what, None if path is None else str(path), field, hint
        super().__init__(self._text())

    def _text(self) -> str:  # not a ``message`` attribute: torch's DataLoader treats those specially
        where = ": ".join(str(p) for p in (self.path, self.field) if p)
        text = f"{where}: {self.what}" if where else self.what
        return f"{text}; {self.hint}" if self.hint else text

    def __str__(self) -> str:
        """``"<path>: <field>: <what>; <hint>"`` with the parts that are given."""
        return self._text()

    def __reduce__(self):  # picklable across worker processes despite keyword-only arguments
        """Unpickle by calling the class with the same parts (keyword-only arguments included)."""
        return _rebuild, (type(self), self.what, self.path, self.field, self.hint)


def user_message(err: BEVLabError) -> str:
    """The one-line text of ``err``.

    For an error re-raised by a DataLoader worker (whose text is the worker's traceback), the original
    error's line.
    """
    text = str(err)
    if "Original Traceback" in text:
        last = text.strip().splitlines()[-1]
        text = last.split(": ", 1)[1] if last.startswith(f"{type(err).__module__}.") else last
    return text


def _rebuild(cls, what, path, field, hint):
    return cls(what, path=path, field=field, hint=hint)


class ConfigError(BEVLabError):
    """A bad option value; ``field`` is the option's name.

    Found when the configuration is parsed or its classes are built, before any data is read.
    """


class DataError(BEVLabError):
    """Data on disk that is missing, malformed or inconsistent; ``path`` is the file."""


class BadSampleError(DataError):
    """One training or evaluation sample cannot be loaded.

    A data module's ``on_bad_sample`` policy decides whether that stops the run or skips the sample.
    """


class WriteError(BEVLabError, OSError):
    """A file could not be written (disk full, no permission); nothing partial is left behind.

    Also an ``OSError``, like the error it replaces.
    """


class ComponentError(BEVLabError):
    """A component (often a plugin's class) that does not fit its extension point.

    Its constructor does not take the arguments the network passes, or its first output breaks the contract
    (``bevlab.models.base``); ``field`` is the option that chose it.
    """


class NonFiniteLossError(BEVLabError):
    """The training loss became NaN or infinite; the run stops before the bad step changes the weights."""


_REASONS = {
    errno.ENOSPC: "the disk is full",
    errno.EDQUOT: "the disk quota is exceeded",
    errno.EACCES: "permission denied",
    errno.EPERM: "operation not permitted",
    errno.EROFS: "the file system is read-only",
    errno.ENOTDIR: "a part of the path is a file, not a folder",
    errno.EISDIR: "it is a folder",
    errno.ENAMETOOLONG: "the name is too long",
    errno.ELOOP: "too many symbolic links",
}


def _reason(err: OSError) -> str:
    return _REASONS.get(err.errno or -1, err.strerror or str(err))


def write_error(
    path: str | Path, err: OSError, rerun: str = "rerun the same command to resume"
) -> WriteError:
    """A :class:`WriteError` for an ``OSError`` raised while writing ``path`` (disk full, permission, ...)."""
    if err.errno in (errno.ENOSPC, errno.EDQUOT):
        todo = f"free space (or choose another output folder), then {rerun}"
    elif err.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        todo = f"make {Path(path).parent} writable (or choose another output folder), then {rerun}"
    else:
        todo = rerun
    return WriteError(f"cannot write ({_reason(err)}); no partial file was left", path=path, hint=todo)


def writable_folder(path: str | Path, option: str = "--out") -> Path:
    """Create the output folder ``path`` (and its parents) if needed and check that it is writable.

    Commands call it before any work, so that a bad ``--out`` costs one line, not a traceback after hours.

    Args:
        path: the output folder.
        option: the command-line option that chose it, for the error.

    Returns:
        ``path``, as a :class:`~pathlib.Path`.

    Raises:
        WriteError: no file can be written there (a read-only file system, a parent that is a regular file,
            ``/proc``, no permission); it names the folder and ``option``.
    """
    import os
    import tempfile

    folder = Path(path)
    hint = f"choose another {option} (a folder you can write to)"
    if folder.exists() and not folder.is_dir():
        raise WriteError("exists and is not a folder", path=folder, field=option, hint=hint)
    for parent in reversed(folder.absolute().parents):  # a regular file where a folder should be
        if parent.exists() and not parent.is_dir():
            raise WriteError(f"cannot create it: {parent} is a file, not a folder", path=folder,
                             field=option, hint=hint)  # fmt: skip
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".bevlab-write-test-", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise WriteError(
            f"cannot write there ({_reason(err)})", path=folder, field=option, hint=hint
        ) from err
    return folder


def os_error(err: OSError) -> BEVLabError:
    """The :class:`BEVLabError` of an ``OSError`` about a file (``err.filename``) that reached the CLI.

    A :class:`WriteError` for errors of writing (permission, read-only, disk full), else a
    :class:`DataError`.
    """
    path = err.filename
    if err.errno in (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM):
        return WriteError(
            f"cannot write or read it ({_reason(err)})", path=path,
            hint="choose another folder or fix its permissions, then rerun the same command",
        )  # fmt: skip
    reason = {
        errno.EEXIST: "a file is where a folder should be",
        errno.ENOENT: "no such file or folder, and it cannot be made there",
    }.get(err.errno or -1, _reason(err))
    hint = "check the path (or choose another output folder), then rerun the same command"
    return DataError(f"cannot create, write or read it ({reason})", path=path, hint=hint)


__all__ = [
    "BEVLabError",
    "BadSampleError",
    "ComponentError",
    "ConfigError",
    "DataError",
    "NonFiniteLossError",
    "WriteError",
    "os_error",
    "user_message",
    "writable_folder",
    "write_error",
]
