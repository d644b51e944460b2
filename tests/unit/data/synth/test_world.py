"""The world's ground truth: class geometry, occluders, traffic, the ego's drive, determinism."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
import shapely
from nuscenes.eval.detection.utils import category_to_detection_name
from shapely.geometry import Polygon

from bevlab.data.protocol import OBJECT_CLASSES, STATIC_CLASSES
from bevlab.data.synth import CATEGORIES, LOCATIONS, build_world
from bevlab.data.synth.objects import tracks_to_boxes


@pytest.fixture(scope="module")
def world():
    return build_world("tiny", seed=11, scenes=8, samples_per_scene=6)


@pytest.fixture(scope="module")
def scenes(world):
    return [world.scene(i) for i in range(len(world.scenes))]


def test_every_location_has_every_static_class(world):
    assert [s.location for s in world.scenes[:4]] == list(LOCATIONS)
    for name in LOCATIONS:
        static = world.location(name).static
        assert set(static) == set(STATIC_CLASSES)
        for cls, geom in static.items():
            assert geom.is_valid and geom.area > 100, (name, cls)


def test_class_geometry_nests_like_nuscenes(world):
    for name in LOCATIONS:
        s = world.location(name).static
        tol = 1e-3 * s["drivable_area"].area
        assert s["lane"].difference(s["road_segment"]).area < tol
        assert s["road_segment"].difference(s["drivable_area"]).area < tol
        assert s["carpark"].difference(s["drivable_area"]).area < tol
        assert s["ped_crossing"].difference(s["drivable_area"]).area < 0.01 * s["ped_crossing"].area
        assert s["walkway"].intersection(s["drivable_area"]).area < tol
        # the classes differ: junctions and parking strips are road but not lane, car parks not road segment
        assert s["road_segment"].area - s["lane"].area > 0.1 * s["road_segment"].area
        assert s["drivable_area"].area > s["road_segment"].area
        # walkways line the roads: most of the road edge is next to a walkway (not at car parks, driveways)
        edge = np.concatenate([np.asarray(p.exterior.coords) for p in s["road_segment"].geoms])
        near = shapely.distance(s["walkway"], shapely.points(edge)) < 0.05
        assert near.mean() > 0.8


def test_occluders_stand_off_the_road_and_occlude(world):
    for name in LOCATIONS:
        loc = world.location(name)
        occ = loc.occluders
        kinds = Counter(occ.name.tolist())
        assert kinds["building"] > 20 and kinds["tree_crown"] == kinds["tree_trunk"] > 0
        ground_level = occ.center[:, 2] - occ.size[:, 2] / 2 < 0.5
        feet = [Polygon(f) for f in occ.footprints()[ground_level]]
        on_road = [f.intersection(loc.drivable).area for f in feet]
        assert max(on_road) < 1e-6
        buildings = occ.name[ground_level] == "building"
        on_walkway = [
            f.intersection(loc.static["walkway"]).area for f, b in zip(feet, buildings, strict=True) if b
        ]
        assert max(on_walkway) < 1e-6
        assert np.median(occ.size[occ.name == "building", 2]) > 5.0


def test_traffic_has_every_class_with_typical_sizes(scenes):
    categories = Counter(t.category for s in scenes for t in s.tracks)
    detection = {category_to_detection_name(c) for c in categories}
    assert set(OBJECT_CLASSES) <= detection, set(OBJECT_CLASSES) - detection
    unmapped = [c for c in categories if category_to_detection_name(c) is None]
    assert {"vehicle.emergency.police", "human.pedestrian.stroller"} & set(unmapped)
    for s in scenes:
        for t in s.tracks:
            typical = np.array(CATEGORIES[t.category].size)
            assert np.all(np.abs(t.size / typical - 1) <= 0.151), (t.category, t.size)


def test_nothing_overlaps_at_any_keyframe(scenes):
    for s in scenes:
        for step in s.keyframe_steps:
            boxes = tracks_to_boxes(s.tracks, step)
            polys = [Polygon(f) for f in boxes.footprints()]
            tree = shapely.STRtree(polys)
            a, b = tree.query(polys, predicate="intersects")
            pairs = [(i, j) for i, j in zip(a, b, strict=True) if i < j]
            overlap = [polys[i].intersection(polys[j]).area for i, j in pairs]
            assert not overlap or max(overlap) < 1e-3, s.plan.name
            ego = Polygon(_ego_box(s, step))
            assert max((ego.intersection(p).area for p in polys), default=0.0) < 1e-6


def _ego_box(scene, step):
    c, s = np.cos(scene.ego_yaw[step]), np.sin(scene.ego_yaw[step])
    f, left = np.array([c, s]), np.array([-s, c])
    centre = scene.ego_xy[step] + 1.35 * f
    return [centre + a * 2.35 * f + b * 0.95 * left for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))]


def test_ego_drives_its_lane_at_realistic_speeds(world, scenes):
    for s in scenes:
        loc = world.location(s.plan.location)
        assert shapely.contains_xy(loc.drivable, s.ego_xy[:, 0], s.ego_xy[:, 1]).all()
        speed = np.linalg.norm(np.diff(s.ego_xy, axis=0), axis=1) / np.diff(s.times)
        assert 2.0 < speed.mean() < 13.0 and speed.max() < 14.0
        heading = np.arctan2(*np.diff(s.ego_xy, axis=0)[:, ::-1].T)
        np.testing.assert_allclose(np.angle(np.exp(1j * (heading - s.ego_yaw[1:]))), 0, atol=0.06)
        yaw_rate = np.abs(np.angle(np.exp(1j * np.diff(s.ego_yaw)))) / np.diff(s.times)
        assert yaw_rate.max() < 1.0  # rad/s


def test_moving_objects_move_and_parked_ones_do_not(scenes):
    moving = [t for s in scenes for t in s.tracks if t.attribute in ("vehicle.moving", "pedestrian.moving")]
    parked = [t for s in scenes for t in s.tracks if t.attribute == "vehicle.parked"]
    assert moving and parked
    assert np.mean([np.linalg.norm(t.xy[-1] - t.xy[0]) > 0.5 for t in moving]) > 0.8
    assert all(np.ptp(t.xy, axis=0).max() == 0 for t in parked)


def test_deterministic_for_a_seed():
    a, b, c = (build_world("tiny", seed=s, scenes=2) for s in (5, 5, 6))
    for name in LOCATIONS[:2]:
        assert a.location(name).static["walkway"].equals(b.location(name).static["walkway"])
        assert not a.location(name).static["walkway"].equals(c.location(name).static["walkway"])
    sa, sb, sc = a.scene(1), b.scene(1), c.scene(1)
    np.testing.assert_array_equal(sa.ego_xy, sb.ego_xy)
    assert len(sa.tracks) == len(sb.tracks)
    assert not np.array_equal(sa.ego_xy, sc.ego_xy)
