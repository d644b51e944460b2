import numpy as np
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from pyquaternion import Quaternion

from bevlab.geometry import (
    invert_rigid,
    quaternion_to_matrix,
    rigid_from_av2,
    rigid_from_nuscenes,
    transform_points,
)

quats = st.tuples(*[st.floats(-1, 1) for _ in range(4)]).filter(lambda q: np.linalg.norm(q) > 0.1)


@given(quats)
@settings(max_examples=50, deadline=None)
def test_quaternion_matches_pyquaternion(q):
    expect = Quaternion(np.array(q) / np.linalg.norm(q)).rotation_matrix
    assert np.allclose(quaternion_to_matrix(q).numpy(), expect, atol=1e-12)


@given(quats, st.tuples(*[st.floats(-100, 100) for _ in range(3)]))
@settings(max_examples=50, deadline=None)
def test_rigid_inverse_and_points(q, t):
    a_from_b = rigid_from_nuscenes(t, q)
    assert torch.allclose(invert_rigid(a_from_b) @ a_from_b, torch.eye(4, dtype=torch.float64), atol=1e-9)
    pts = torch.randn(5, 3, dtype=torch.float64)
    hom = torch.cat([pts, torch.ones(5, 1, dtype=torch.float64)], 1)
    assert torch.allclose(transform_points(a_from_b, pts), (hom @ a_from_b.T)[:, :3])


def test_av2_rows_batch():
    qw = np.array([1.0, np.cos(0.5)])
    qz = np.array([0.0, np.sin(0.5)])
    zeros = np.zeros(2)
    t = rigid_from_av2(qw, zeros, zeros, qz, np.array([1.0, 2.0]), zeros, zeros)
    assert t.shape == (2, 4, 4)
    assert torch.allclose(t[1, :3, :3], torch.tensor(Quaternion(axis=[0, 0, 1], angle=1.0).rotation_matrix))
