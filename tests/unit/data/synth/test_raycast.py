"""The ray caster and box geometry against hand-computed cases and shapely."""

from __future__ import annotations

import numpy as np
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from bevlab.data.synth.boxes import Boxes, footprints_overlap
from bevlab.data.synth.raycast import GROUND, NOTHING, cast, face_normals, local_points


def _boxes(centers, sizes, yaws) -> Boxes:
    n = len(yaws)
    return Boxes(
        np.array(centers, float),
        np.array(sizes, float),
        np.array(yaws, float),
        np.array(["car"] * n),
        np.full((n, 3), 0.5),
    )


def test_ground_and_sky():
    origin = np.array([0.0, 0.0, 2.0])
    dirs = np.array([[1.0, 0.0, -1.0], [1.0, 0.0, 0.5], [0.0, 1.0, -0.1]])
    hits = cast(origin, dirs, Boxes.empty(), [])
    assert hits.index.tolist() == [GROUND, NOTHING, GROUND]
    np.testing.assert_allclose(hits.t[[0, 2]], [2.0, 20.0])
    np.testing.assert_allclose(
        hits.points(origin, dirs)[[0, 2]], [[2.0, 0.0, 0.0], [0.0, 20.0, 0.0]], atol=1e-12
    )


def test_box_face_by_hand():
    # a 2 m wide, 4 m long, 1.5 m tall box centred 10 m ahead, turned by 90 degrees: its length runs along y
    boxes = _boxes([[10.0, 0.0, 0.75]], [[2.0, 4.0, 1.5]], [np.pi / 2])
    origin = np.array([0.0, 0.0, 1.0])
    dirs = np.array([[1.0, 0.0, 0.0], [1.0, 0.3, 0.0], [1.0, 0.0, -0.5]])
    hits = cast(origin, dirs, boxes, [slice(None)])
    # ray 0 meets the face x = 9 (the box's width is along world x): t = 9
    assert hits.index[0] == 0 and np.isclose(hits.t[0], 9.0)
    # the face hit is on the box's width axis (local y = world -x after the turn), its positive side
    assert hits.axis[0] == 1 and hits.sign[0] == 1
    np.testing.assert_allclose(face_normals(boxes, hits)[0], [-1.0, 0.0, 0.0], atol=1e-12)
    # ray 1 (horizontal): y = 0.3 t is already 2.7 > 2 (half length) at the face x = 9: a miss, and no ground
    assert hits.index[1] == NOTHING
    # ray 2 reaches the ground at t = 2 before the box
    assert hits.index[2] == GROUND and np.isclose(hits.t[2], 2.0)
    local = local_points(boxes, hits, hits.points(origin, dirs))
    np.testing.assert_allclose(local[0], [0.0, 1.0, 1.0], atol=1e-12)  # along, across, height above the base


def test_nearest_of_two_boxes_and_candidates():
    boxes = _boxes([[20.0, 0.0, 1.0], [10.0, 0.0, 1.0]], [[2, 2, 2], [2, 2, 2]], [0.0, 0.3])
    origin = np.array([0.0, 0.0, 1.0])
    dirs = np.array([[1.0, 0.0, 0.0]])
    assert cast(origin, dirs, boxes, [slice(None), slice(None)]).index[0] == 1
    # a box that is not a candidate for the ray is ignored
    assert cast(origin, dirs, boxes, [slice(None), np.zeros(0, int)]).index[0] == 0
    # max_t cuts hits off
    assert cast(origin, dirs, boxes, [slice(None)] * 2, max_t=5.0).index[0] == NOTHING


@settings(max_examples=60, deadline=None)
@given(
    st.floats(-np.pi, np.pi),
    st.floats(0.5, 5.0),
    st.floats(0.5, 5.0),
    st.floats(0.5, 3.0),
    st.floats(5.0, 30.0),
    st.floats(-5.0, 5.0),
    st.floats(-np.pi, np.pi),
    st.floats(-0.3, 0.05),
)
def test_hit_point_lies_on_the_box_surface(yaw, w, length, h, dist, lateral, ray_yaw, ray_dz):
    boxes = _boxes([[dist, lateral, h / 2]], [[w, length, h]], [yaw])
    origin = np.array([0.0, 0.0, 1.5])
    d = np.array([[np.cos(ray_yaw), np.sin(ray_yaw), ray_dz]])
    hits = cast(origin, d, boxes, [slice(None)])
    if hits.index[0] != 0:
        # a miss must be a real miss: no point along the ray (before the ground) is inside the box
        t_end = hits.t[0] if np.isfinite(hits.t[0]) else 100.0
        ts = np.linspace(0, t_end, 4000)[:, None]
        assert not boxes.contains(origin + ts * d, margin=-1e-3).any()
        return
    p = hits.points(origin, d)
    assert boxes.contains(p, margin=1e-9).all()
    assert not boxes.contains(p, margin=-1e-6).any()  # on the surface, not inside
    n = face_normals(boxes, hits)[0]
    assert n @ d[0] < 0  # the face looks back at the ray


@settings(max_examples=100, deadline=None)
@given(
    st.lists(st.floats(-4, 4), min_size=6, max_size=6), st.lists(st.floats(0.2, 3), min_size=4, max_size=4)
)
def test_footprints_overlap_agrees_with_shapely(pose, size):
    a = _boxes([[pose[0], pose[1], 0.5]], [[size[0], size[1], 1]], [pose[2]]).footprints()[0]
    b = _boxes([[pose[3], pose[4], 0.5]], [[size[2], size[3], 1]], [pose[5]]).footprints()[0]
    inter = shapely.Polygon(a).intersection(shapely.Polygon(b)).area
    if inter > 1e-6:
        assert footprints_overlap(a, b)
    elif shapely.Polygon(a).distance(shapely.Polygon(b)) > 1e-6:
        assert not footprints_overlap(a, b)
