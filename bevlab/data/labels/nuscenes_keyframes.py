"""The keyframe records of nuScenes' two largest tables, read without parsing the rest of them.

A camera-keyframe index reads about 34 k of the 2.6 M ``sample_data`` records of v1.0-trainval (1.3 GB) and
as many of its 2.6 M ``ego_pose`` records (0.5 GB); label generation a few times that. ``json.load`` of both
files costs about 30 CPU-s and 6 GiB. Here the raw bytes are scanned, a piece at a time, for the keys that
select a record (``"is_key_frame":`` but for ``false``, ``"token": "<wanted>"``) and only the records that
hold one are decoded, with the ``json`` module: the same dicts, in file order, as filtering ``json.load``'s
list.

What makes that exact: a JSON object key with its quotes (``"is_key_frame"`` followed by ``:``) cannot lie
inside a JSON string, whatever the formatting, key order or indentation; nuScenes records are flat objects
(no ``{`` or ``}`` outside strings but their own), so the record around a key runs from the ``{`` before it to
the ``}`` after it. Every decoded record is checked (it parses, it is an element of the top-level list, it
holds the key that selected it), and anything unexpected (a brace inside a string, an escaped token, a file
that is not a JSON list) raises :class:`ScanError`: the caller then reads the whole file
(:class:`~bevlab.data.labels.nuscenes_tables.NuScenesTables` logs the reason). Records that are skipped are
not parsed, so a syntax error inside one of them goes unnoticed.
"""

from __future__ import annotations

import json
import re
from collections.abc import Collection, Iterator
from pathlib import Path

CHUNK_BYTES = 64 << 20
"""Bytes read at a time: the peak memory of a scan is about this plus the records kept."""

_KEYFRAME = re.compile(rb'"is_key_frame"\s*:(?!\s*false\b)')
_CALIBRATION = re.compile(rb'"calibrated_sensor_token"\s*:\s*"([^"\\]*)(["\\])')
_TOKEN = re.compile(rb'"token"\s*:\s*"([^"\\]*)(["\\])')
_HEAD = re.compile(rb"\s*\[")
_TAIL = re.compile(rb"\s*\]\s*\Z")
_EMPTY = re.compile(rb"\s*\[\s*\]\s*\Z")
_SPACE = b" \t\n\r"


class ScanError(ValueError):
    """The file does not look as the scan expects; the message says why (the caller reads it whole)."""


def keyframe_sample_data(
    path: str | Path, other_calibrations: Collection[str] = (), chunk_bytes: int = CHUNK_BYTES
) -> list[dict]:
    """The keyframe records of a ``sample_data.json``, in file order, but for those of ``other_calibrations``.

    The same dicts as ``[r for r in json.load(f) if r["is_key_frame"] and r.get("calibrated_sensor_token")
    not in other_calibrations]`` (an unhashable token is kept).

    Args:
        path: the ``sample_data.json`` file.
        other_calibrations: drop the records of these calibrations (``calibrated_sensor`` tokens: those of
            the channels not wanted).
        chunk_bytes: bytes read at a time.

    Returns:
        The records.

    Raises:
        ScanError: the file does not look as expected (the message says why).
        OSError: the file cannot be read.
    """
    other = set(other_calibrations)
    other_bytes = {t.encode() for t in other if isinstance(t, str)}
    out = []
    for buf, cut in _pieces(path, chunk_bytes):
        for m in _KEYFRAME.finditer(buf, 0, cut):
            start, end = _bounds(buf, m, cut)
            if other_bytes:
                c = _CALIBRATION.search(buf, start, end)
                if c is not None and c.group(2) == b'"' and c.group(1) in other_bytes:
                    continue  # another channel's (decoded below when the bytes cannot tell)
            record = _record(buf, start, end, "is_key_frame")
            if record["is_key_frame"] and not _of(record, other):  # a flag that is not a boolean: as json's
                out.append(record)
    return out


def _of(record: dict, calibrations: set) -> bool:
    """Whether ``record["calibrated_sensor_token"]`` is one of ``calibrations`` (not when it has none)."""
    token = record.get("calibrated_sensor_token")
    return not isinstance(token, list | dict) and token in calibrations


def records_by_token(path: str | Path, tokens: Collection[str], chunk_bytes: int = CHUNK_BYTES) -> list[dict]:
    """The records of a table file whose ``token`` is one of ``tokens``, in file order.

    The same dicts as ``[r for r in json.load(f) if r["token"] in tokens]`` (e.g. the ``ego_pose`` records
    of some ``sample_data``).

    Args:
        path: a table file (a JSON list of flat records).
        tokens: the tokens wanted (strings).
        chunk_bytes: bytes read at a time.

    Returns:
        The records.

    Raises:
        ScanError: the file does not look as expected, or a wanted token is not a string.
        OSError: the file cannot be read.
    """
    wanted = set(tokens)
    if not all(isinstance(t, str) for t in wanted):
        raise ScanError("a wanted token is not a string")
    wanted_bytes = {t.encode() for t in wanted}
    out = []
    for buf, cut in _pieces(path, chunk_bytes):
        hits = [m for m in _TOKEN.finditer(buf, 0, cut) if m.group(1) in wanted_bytes or m.group(2) != b'"']
        for m in hits:
            if m.group(2) != b'"':
                raise ScanError(f"the token at byte {m.start()} of a piece holds an escape sequence")
            start, end = _bounds(buf, m, cut)
            record = _record(buf, start, end, "token")
            if record["token"] != m.group(1).decode():
                raise ScanError(f"record at byte {start} of a piece: its token is not the one found")
            out.append(record)
    return out


def sample_data_of(records: list[dict], other_calibrations: Collection[str] = ()) -> list[dict]:
    """What :func:`keyframe_sample_data` reads, filtered from the whole list of ``sample_data`` records.

    A record without ``is_key_frame`` is kept (for the reverse index to report, as nuscenes-devkit's does).
    """
    other = set(other_calibrations)
    out = []
    for record in records:
        if record.get("is_key_frame", True) and not _of(record, other):
            out.append(record)
    return out


def _pieces(path: str | Path, chunk_bytes: int) -> Iterator[tuple[bytearray, int]]:
    """``(buffer, cut)``: the file in pieces, each ``buffer[:cut]`` ending just after a ``}``.

    What follows the last ``}`` is carried into the next piece, so that a flat record is whole in one. The
    buffer is reused (read into, not reallocated: a third of the CPU of ``read``): use a piece before asking
    for the next. Checks that the file is a JSON list (``[`` first, ``]`` last).
    """
    buf, size, first = bytearray(2 * chunk_bytes), 0, True
    with open(path, "rb", buffering=0) as f:
        while True:
            if len(buf) - size < chunk_bytes:  # a record longer than a chunk
                buf.extend(bytes(chunk_bytes))
            with memoryview(buf) as view, view[size : size + chunk_bytes] as free:
                n = f.readinto(free)
            if not n:
                break
            size += n
            cut = buf.rfind(b"}", 0, size) + 1
            if cut == 0:
                continue
            if first:
                if not _HEAD.match(buf, 0, size):
                    raise ScanError("it does not start with '[' (not a JSON list)")
                first = False
            yield buf, cut
            buf[: size - cut] = buf[cut:size]
            size -= cut
    rest = bytes(buf[:size])
    if first:  # no record at all
        if not _EMPTY.match(rest):
            raise ScanError("it is not a JSON list of objects")
        return
    if not _TAIL.match(rest):
        raise ScanError("it does not end with ']' after its last record (truncated?)")


def _bounds(buf: bytearray, m: re.Match, cut: int) -> tuple[int, int]:
    """``(start, end)`` of the flat record around key match ``m``: from the ``{`` before it past the ``}``."""
    start = buf.rfind(b"{", 0, m.start())
    end = buf.find(b"}", m.end(), cut) + 1
    if start < 0 or end == 0:
        raise ScanError(f"no record boundary around the key at byte {m.start()} of a piece")
    return start, end


def _record(buf: bytearray, start: int, end: int, key: str) -> dict:
    """``buf[start:end]`` decoded and checked: a record of the top-level list, holding ``key``."""
    i = start - 1
    while i >= 0 and buf[i] in _SPACE:
        i -= 1
    if i < 0 or buf[i] not in b"[,":
        raise ScanError(f"the object at byte {start} of a piece is not an element of the top-level list")
    try:
        record = json.loads(buf[start:end])
    except (ValueError, UnicodeDecodeError) as err:  # a brace inside a string, a nested object, ...
        raise ScanError(f"the record at byte {start} of a piece does not parse on its own ({err})") from None
    if not isinstance(record, dict) or key not in record:
        raise ScanError(f"the object at byte {start} of a piece is not the record of its {key!r} key")
    return record


__all__ = ["CHUNK_BYTES", "ScanError", "keyframe_sample_data", "records_by_token", "sample_data_of"]
