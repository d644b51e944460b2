"""Argoverse 2 images are not rectified: clips undistort them so that the pinhole K of the warps holds."""

import cv2
import numpy as np

from bevlab.data.clip_dataset import load_image

K = np.array([[180.0, 0.0, 95.3], [0.0, 180.0, 130.1], [0.0, 0.0, 1.0]])
DISTORTION = (-0.240732, -0.212243, 0.325902)  # the real ring_front_center's k1, k2, k3
HW = (256, 192)


def distorted_pixel(u: float, v: float) -> tuple[float, float]:
    """Where Argoverse 2's model puts pinhole pixel (u, v): x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6)."""
    x, y = (u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1]
    r2 = x * x + y * y
    f = 1 + DISTORTION[0] * r2 + DISTORTION[1] * r2**2 + DISTORTION[2] * r2**3
    return K[0, 2] + K[0, 0] * x * f, K[1, 2] + K[1, 1] * y * f


def centroid(image: np.ndarray) -> np.ndarray:
    v, u = np.nonzero(image[..., 0] > 60)
    w = image[v, u, 0].astype(float)
    return np.array([np.average(u, weights=w), np.average(v, weights=w)])


def test_a_distorted_dot_lands_on_its_pinhole_pixel(tmp_path):
    target = np.array([160.0, 230.0])  # near the bottom right corner, where distortion is strongest
    ud, vd = distorted_pixel(*target)
    assert np.hypot(ud - target[0], vd - target[1]) > 10  # the effect is there
    image = np.zeros((*HW, 3), np.uint8)
    cv2.circle(image, (round(ud * 16), round(vd * 16)), 2 * 16, (255, 255, 255), -1, cv2.LINE_AA, shift=4)
    path = tmp_path / "dot.png"
    cv2.imwrite(str(path), image)
    raw = load_image(str(path), HW, HW)
    np.testing.assert_allclose(centroid(raw), [ud, vd], atol=0.5)
    fixed = load_image(str(path), HW, HW, K, DISTORTION)
    np.testing.assert_allclose(centroid(fixed), target, atol=1.0)
    half = load_image(str(path), HW, (128, 96), K, DISTORTION)  # resized after undistortion
    np.testing.assert_allclose(centroid(half), (target + 0.5) / 2 - 0.5, atol=1.0)
    assert np.array_equal(load_image(str(path), HW, HW, K, (0.0, 0.0, 0.0)), raw)  # synthetic world: no-op
