"""Checks of values read from dataset files: record fields are untrusted input.

A path built from a record must stay under the dataset's root, a name that becomes a file name must not leave
the folder it is written to, a size must be a positive whole number of pixels. Each check returns the value or
raises a :class:`~bevlab.errors.DataError` naming the file (``source``), the record and field (``field``,
e.g. ``sample_data '<token>': filename``) and what to do. See docs/reliability.md.
"""

from __future__ import annotations

import math
import numbers
import os
from pathlib import Path
from typing import Any

from bevlab.errors import DataError

RESTORE = "fix or restore this record (re-extract the dataset's metadata archive)"
MAX_IMAGE_SIDE = 100_000
"""Pixels; a larger width or height in a record is corrupt (the largest camera images are ~8k)."""


def path_under(root: str | Path, value: Any, *, source: str | Path, field: str) -> Path:
    """``root / value`` for a relative path ``value`` of a record that stays under ``root``.

    The check is lexical: a symbolic link inside the dataset may point anywhere, as real datasets spread over
    disks do.

    Raises:
        DataError: ``value`` is absolute, leaves ``root`` with ``..``, is empty, holds NUL or is not a string.
    """
    if not isinstance(value, str) or not value.strip():
        raise DataError(
            f"must be a relative file path, got {value!r}", path=source, field=field, hint=RESTORE
        )
    if "\0" in value:
        raise DataError(f"holds a NUL character: {value!r}", path=source, field=field, hint=RESTORE)
    normal = os.path.normpath(value)
    if os.path.isabs(value) or normal == os.pardir or normal.startswith(os.pardir + os.sep):
        raise DataError(
            f"points outside the dataset's root {root}: {value!r}", path=source, field=field,
            hint="bevlab reads only files under the dataroot; " + RESTORE,
        )  # fmt: skip
    return Path(root) / normal


def file_key(value: Any, *, source: str | Path, field: str) -> str:
    """``value`` when it can name a file inside a folder (a label's key).

    That is a non-empty string whose ``/``-separated parts are names (not empty, ``.`` or ``..``, no NUL or
    backslash), not an absolute path.

    Raises:
        DataError: it cannot (a token such as ``../../x`` would write outside the label folder).
    """
    bad = not isinstance(value, str) or not value or "\0" in value or "\\" in value or value.startswith("/")
    if not bad:
        bad = any(part in ("", ".", "..") for part in value.split("/"))
    if bad:
        raise DataError(
            f"cannot name a file (a token must not be empty, absolute or hold '..', '.', '\\\\' or NUL), got "
            f"{value!r}", path=source, field=field, hint=RESTORE,
        )  # fmt: skip
    return value


def image_side(value: Any, *, source: str | Path, field: str) -> int:
    """A width or height in pixels, checked to be a whole number in ``1 .. MAX_IMAGE_SIDE``.

    Raises:
        DataError: NaN, 0, negative, fractional or absurd values (they would scale K wrongly, silently).
    """
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or value != int(value) or not 1 <= value <= MAX_IMAGE_SIDE:
        raise DataError(
            f"must be a whole number of pixels in 1..{MAX_IMAGE_SIDE}, got {value!r}", path=source,
            field=field, hint=RESTORE,
        )  # fmt: skip
    return int(value)


def record_field(record: Any, name: str, *, source: str | Path, what: str) -> Any:
    """``record[name]``, checked.

    Raises:
        DataError: the record is not a mapping or lacks the field; the error names the record (``what``,
            e.g. ``sample_data '<token>'``) and the field.
    """
    if not isinstance(record, dict):
        raise DataError(f"is not a record (a JSON object), got {type(record).__name__}", path=source,
                        field=what, hint=RESTORE)  # fmt: skip
    if name not in record:
        raise DataError("is missing", path=source, field=f"{what}: {name}", hint=RESTORE)
    return record[name]


__all__ = ["MAX_IMAGE_SIDE", "file_key", "image_side", "path_under", "record_field"]
