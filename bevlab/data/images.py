"""Camera images as a clip needs them: decoded, checked against their calibration, resized (see docs/data.md).

A JPEG is complete when its entropy-coded scans end with the end-of-image marker; bytes after that marker
(camera metadata, a second image, padding) are ignored, as every decoder does. An image whose size differs
from the calibrated one (``sample_data`` width and height, the size K is given for) is rescaled with a warning
when it has the calibrated aspect ratio (a uniformly resized copy of the dataset: the scaled K holds), and
refused otherwise (cropped or padded: no scaling of K would hold).
"""

from __future__ import annotations

import logging

import cv2
import numpy as np

from bevlab.errors import BadSampleError

log = logging.getLogger("bevlab.data")

RESTORE = "restore the file from the dataset's archive"
ASPECT_TOLERANCE = 0.01
"""An image of another size counts as a resized copy of its calibrated size when its height is within one
pixel (or 1 %) of the calibrated aspect ratio's height for its width."""
_SOF_MARKERS = frozenset({*range(0xC0, 0xC4), *range(0xC5, 0xC8), *range(0xC9, 0xCC), *range(0xCD, 0xD0)})
_warned: set[tuple[tuple[int, int], tuple[int, int]]] = set()


def jpeg_layout(data: bytes) -> tuple[bool, tuple[int, int] | None] | None:
    """``(complete, (height, width))`` of JPEG bytes (``None`` when ``data`` is not a JPEG).

    Walks the marker segments from the start-of-image marker; ``complete`` when an end-of-image marker
    follows the last scan (anything after it is ignored), ``False`` for a file cut short or with a broken
    segment. The size is the frame header's (``None`` when there is none).
    """
    if data[:2] != b"\xff\xd8":
        return None
    n, pos, size = len(data), 2, None
    while pos < n:
        if data[pos] != 0xFF:
            return False, size
        while pos < n and data[pos] == 0xFF:  # fill bytes
            pos += 1
        if pos >= n:
            return False, size
        marker = data[pos]
        pos += 1
        if marker == 0xD9:  # end of image
            return True, size
        if 0xD0 <= marker <= 0xD7 or marker == 0x01:  # no length
            continue
        if pos + 2 > n:
            return False, size
        length = int.from_bytes(data[pos : pos + 2], "big")
        if length < 2 or pos + length > n:
            return False, size
        if marker in _SOF_MARKERS and length >= 7:
            size = (
                int.from_bytes(data[pos + 3 : pos + 5], "big"),
                int.from_bytes(data[pos + 5 : pos + 7], "big"),
            )
        pos += length
        if marker == 0xDA:  # start of scan: entropy-coded data up to the next marker
            while True:
                i = data.find(b"\xff", pos)
                if i < 0 or i + 1 >= n:
                    return False, size
                following = data[i + 1]
                if following == 0x00 or 0xD0 <= following <= 0xD7:  # stuffed byte, restart marker
                    pos = i + 2
                elif following == 0xFF:
                    pos = i + 1
                else:
                    pos = i
                    break
    return False, size


def _read(path: str) -> bytes:
    try:
        with open(path, "rb") as f:
            return f.read()
    except FileNotFoundError:
        raise BadSampleError("camera image does not exist", path=path, hint=RESTORE) from None
    except IsADirectoryError:
        raise BadSampleError("camera image is a folder, not a file", path=path, hint=RESTORE) from None
    except OSError as err:
        raise BadSampleError(
            f"camera image cannot be read ({err.strerror})", path=path, hint=RESTORE
        ) from None


def _corrupt(path: str) -> BadSampleError:
    return BadSampleError("camera image does not decode (truncated or corrupt)", path=path, hint=RESTORE)


def _reduced_flag(image_hw: tuple[int, int], size_hw: tuple[int, int]) -> int:
    """The OpenCV imread flag for a JPEG of ``image_hw`` that will be resized to ``size_hw``.

    The strongest reduction (1/8, 1/4 or 1/2) that divides ``image_hw`` exactly and still leaves at least
    ``size_hw`` (decoding fewer pixels is faster), else full size.
    """
    h, w = image_hw
    reduced = (
        (8, cv2.IMREAD_REDUCED_COLOR_8),
        (4, cv2.IMREAD_REDUCED_COLOR_4),
        (2, cv2.IMREAD_REDUCED_COLOR_2),
    )
    for factor, flag in reduced:
        if h % factor == 0 and w % factor == 0 and h // factor >= size_hw[0] and w // factor >= size_hw[1]:
            return flag
    return cv2.IMREAD_COLOR


def undistort(
    image: np.ndarray, intrinsics: np.ndarray, distortion: tuple[float, float, float]
) -> np.ndarray:
    """The pinhole image of the same ``intrinsics`` and size from a radially distorted one, bilinear.

    The distortion is Argoverse 2's model, ``x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6)`` in normalised
    coordinates; all three zero returns ``image`` itself.
    """
    k1, k2, k3 = (float(v) for v in distortion)
    if k1 == k2 == k3 == 0.0:
        return image
    return cv2.undistort(image, np.asarray(intrinsics, dtype=np.float64), np.array([k1, k2, 0.0, 0.0, k3]))


def check_image_size(path: str, actual_hw: tuple[int, int], calibrated_hw: tuple[int, int]) -> None:
    """Warn (once per pair of sizes) when an image is a resized copy of its calibrated size.

    Raises:
        BadSampleError: its aspect ratio differs from the calibrated one (K would not match it).
    """
    if tuple(actual_hw) == tuple(calibrated_hw):
        return
    (ah, aw), (ch, cw) = actual_hw, calibrated_hw
    resized_h = ch * aw / cw  # the height of a resized copy of that width (rounded to whole pixels)
    if abs(ah - resized_h) > max(1.0, ASPECT_TOLERANCE * ah):
        raise BadSampleError(
            f"camera image is {aw} x {ah} pixels, but its calibration (sample_data width x height, the "
            f"size K is given for) says {cw} x {ch}: another aspect ratio (cropped or padded), so K does not "
            "fit it",
            path=path, hint=f"{RESTORE}, or fix the record's width and height",
        )  # fmt: skip
    if (tuple(actual_hw), tuple(calibrated_hw)) not in _warned:
        _warned.add((tuple(actual_hw), tuple(calibrated_hw)))
        log.warning(
            "camera image %s is %d x %d pixels, its calibration says %d x %d (the same aspect ratio): "
            "rescaled, K scaled to match (further images of this size are rescaled without a warning)",
            path, aw, ah, cw, ch,
        )  # fmt: skip


def load_image(
    path: str,
    stored_hw: tuple[int, int],
    size_hw: tuple[int, int],
    intrinsics: np.ndarray | None = None,
    distortion: tuple[float, float, float] | None = None,
) -> np.ndarray:
    """RGB uint8 ``(H, W, 3)`` resized (not cropped) to ``size_hw``.

    ``stored_hw`` is the calibrated size (K's). JPEGs decode at 1/2, 1/4 or 1/8 scale when that still exceeds
    the target (faster, and pixel edges still map to pixel edges). With ``distortion`` (and the calibrated
    ``intrinsics``) the decoded image is undistorted first. A missing, truncated or corrupt file, or one of
    another aspect ratio than its calibration, is a :class:`BadSampleError` naming it.
    """
    data = _read(path)
    layout = jpeg_layout(data)
    if layout is not None and not layout[0]:
        raise _corrupt(path)  # OpenCV would decode a truncated JPEG to a grey-filled image
    actual_hw = layout[1] if layout is not None else None
    flag = _reduced_flag(actual_hw, size_hw) if actual_hw else cv2.IMREAD_COLOR
    bgr = cv2.imdecode(np.frombuffer(data, np.uint8), flag) if data else None
    if bgr is None or bgr.ndim != 3:
        raise _corrupt(path)
    if actual_hw is None:
        actual_hw = tuple(bgr.shape[:2])
    check_image_size(path, actual_hw, stored_hw)
    if distortion is not None:
        import torch

        from bevlab.geometry import scale_intrinsics

        k = scale_intrinsics(torch.from_numpy(np.asarray(intrinsics, np.float64)), stored_hw, bgr.shape[:2])
        bgr = undistort(bgr, k.numpy(), distortion)
    if bgr.shape[:2] != tuple(size_hw):
        bgr = cv2.resize(bgr, (size_hw[1], size_hw[0]), interpolation=cv2.INTER_AREA)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


__all__ = ["check_image_size", "jpeg_layout", "load_image", "undistort"]
