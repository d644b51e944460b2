"""Checks of what a caller pushes into :class:`~bevlab.inference.BEVStream`: a frame is untrusted input.

A NaN in a pose or in K would silently turn every later prediction of the stream (the buffered frames are
warped with it) into garbage; a pose that is not a rigid transform (scaled, sheared) warps the ground plane
wrongly. Each check raises a :class:`~bevlab.errors.DataError` naming the argument.
"""

from __future__ import annotations

import numpy as np
import torch

from bevlab.errors import DataError

RIGID_TOLERANCE = 1e-3
"""Largest deviation of ``R^T R`` from the identity (and of ``det R`` from 1) of an accepted pose."""


def _array(value, name: str, shape: tuple[int, int]) -> np.ndarray:
    try:
        m = (
            value.detach().cpu().double().numpy()
            if isinstance(value, torch.Tensor)
            else np.asarray(value, float)
        )
    except (TypeError, ValueError) as err:
        raise DataError(f"must be a {shape[0]} x {shape[1]} matrix of numbers ({err})", field=name) from None
    if m.shape != shape:
        raise DataError(f"expected a {shape[0]} x {shape[1]} matrix, got shape {tuple(m.shape)}", field=name)
    if not np.isfinite(m).all():
        raise DataError("holds NaN or inf", field=name, hint="pass a valid calibration / pose for this frame")
    return m


def check_intrinsics(value, name: str = "intrinsics") -> None:
    """A finite pinhole K: ``fx, fy > 0``, last row ``0 0 1``."""
    k = _array(value, name, (3, 3))
    if not (k[0, 0] > 0 and k[1, 1] > 0 and np.allclose(k[2], [0.0, 0.0, 1.0])):
        raise DataError(
            f"must be a pinhole matrix (fx, fy > 0, last row 0 0 1), got {k.tolist()}", field=name
        )


def check_rigid(value, name: str) -> None:
    """A finite rigid transform: orthonormal rotation with determinant 1, last row ``0 0 0 1``."""
    m = _array(value, name, (4, 4))
    r = m[:3, :3]
    rigid = (
        np.allclose(m[3], [0.0, 0.0, 0.0, 1.0])
        and np.abs(r.T @ r - np.eye(3)).max() <= RIGID_TOLERANCE
        and abs(np.linalg.det(r) - 1.0) <= RIGID_TOLERANCE
    )
    if not rigid:
        raise DataError(
            "must be a rigid transform (a rotation and a translation in metres, last row 0 0 0 1), got "
            f"{np.round(m, 4).tolist()}", field=name,
            hint="pass the camera pose, not a projection or a scaled matrix",
        )  # fmt: skip


def check_image(image) -> None:
    """Check that ``image`` is a non-empty RGB image and, when float, finite.

    Finiteness is checked for a numpy array or a CPU tensor only (on the host); other types pass on to
    ``resize_image``, which names the wrong type.

    Raises:
        DataError: the image is empty or holds NaN or inf values.
    """
    if isinstance(image, np.ndarray):
        h, w = image.shape[:2] if image.ndim >= 2 else (0, 0)
        floating = np.issubdtype(image.dtype, np.floating)
        finite = not floating or bool(np.isfinite(image).all())
    elif isinstance(image, torch.Tensor):
        h, w = image.shape[-2:] if image.ndim >= 2 else (0, 0)
        # on an accelerator the check would wait for the device every frame: there the model's output shows it
        checked = image.is_floating_point() and image.device.type == "cpu"
        finite = not checked or bool(torch.isfinite(image).all())
    else:
        return  # resize_image names the wrong type
    if h == 0 or w == 0:
        raise DataError(f"is empty (shape {tuple(image.shape)})", field="image")
    if not finite:
        raise DataError("holds NaN or inf pixel values", field="image", hint="pass the decoded camera image")


def check_frame(image, intrinsics, world_from_cam, world_from_ground=None) -> None:
    """Every check of :meth:`BEVStream.push`'s arguments."""
    check_image(image)
    check_intrinsics(intrinsics)
    check_rigid(world_from_cam, "world_from_cam")
    if world_from_ground is not None:
        check_rigid(world_from_ground, "world_from_ground")


__all__ = ["check_frame", "check_image", "check_intrinsics", "check_rigid"]
