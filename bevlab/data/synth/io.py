"""Atomic file writes: a temporary file in the same folder, then ``os.replace`` (no half file looks
complete)."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from bevlab.errors import write_error


def _temp(path: Path) -> Path:
    return path.with_name(f".{path.name}.tmp{os.getpid()}")


def _atomic(path: Path, write) -> None:
    """``write(tmp)`` then rename to ``path``; on any failure the temp file is removed, and an ``OSError``
    (disk full, permission) becomes a :class:`bevlab.errors.WriteError` naming ``path``."""
    tmp = _temp(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write(tmp)
        os.replace(tmp, path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise write_error(path, err) from err
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def remove_stale_temp_files(folder: Path) -> int:
    """Delete the temp files a killed run left under ``folder`` (only names :func:`_temp` makes)."""
    stale = [p for p in Path(folder).rglob(".*.tmp*") if p.name.rsplit(".tmp", 1)[1].isdigit()]
    for p in stale:
        p.unlink(missing_ok=True)
    return len(stale)


def write_bytes(path: Path, data: bytes) -> None:
    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            f.write(data)

    _atomic(path, write)


def write_json(path: Path, obj: Any, indent: int | None = 0) -> None:
    write_bytes(path, json.dumps(obj, indent=indent).encode())


def encode_image(image: np.ndarray, ext: str, quality: int = 92) -> bytes:
    """``(H, W, 3)`` RGB (or ``(H, W)``) uint8 -> JPEG/PNG bytes."""
    if image.ndim == 3:
        image = image[:, :, ::-1]  # OpenCV wants BGR
    params = [cv2.IMWRITE_JPEG_QUALITY, quality] if ext == ".jpg" else [cv2.IMWRITE_PNG_COMPRESSION, 3]
    ok, buf = cv2.imencode(ext, np.ascontiguousarray(image), params)
    if not ok:
        raise RuntimeError(f"could not encode a {ext} image of shape {image.shape}")
    return buf.tobytes()


def write_feather(path: Path, table) -> None:
    """A pandas DataFrame as Feather (Arrow IPC, lz4) via a temporary file."""
    import pyarrow as pa
    import pyarrow.feather as feather

    arrow = pa.Table.from_pandas(table, preserve_index=False)
    _atomic(path, lambda tmp: feather.write_feather(arrow, tmp, compression="lz4"))
