"""The Argoverse 2 output: av2's loaders read it, and its LiDAR, map and annotations agree with the world."""

from __future__ import annotations

import cv2
import numpy as np
import shapely
from av2.datasets.sensor.av2_sensor_dataloader import AV2SensorDataLoader
from av2.map.map_api import ArgoverseStaticMap
from av2.structures.sweep import Sweep

from bevlab.data.synth.av2_writer import log_id
from bevlab.data.synth.objects import CATEGORIES

from .checks import share_on_surfaces


def test_loaders_read_every_log(synth_av2, av2_world):
    for split in ("train", "val"):
        loader = AV2SensorDataLoader(synth_av2 / split, synth_av2 / split)
        expected = sorted(log_id(av2_world, p.index) for p in av2_world.scenes if p.split == split)
        assert loader.get_log_ids() == expected
        for log in expected:
            stamps = loader.get_ordered_log_lidar_timestamps(log)
            assert len(stamps) == av2_world.params.steps_per_scene == 6
            assert np.all(np.diff(stamps) == 100_000_000)  # 10 Hz, nanoseconds
            cam = loader.get_log_pinhole_camera(log, "ring_front_center")
            assert (cam.height_px, cam.width_px) == (128, 96)  # portrait like the real camera
            for ts in stamps:
                img = loader.get_closest_img_fpath(log, "ring_front_center", ts)
                assert img is not None and int(img.stem) == ts
                assert cv2.imread(str(img)).shape[:2] == (128, 96)
                assert len(loader.get_labels_at_lidar_timestamp(log, ts).cuboids) > 0
            assert loader.get_city_name(log) in {"PIT", "WDC", "MIA", "ATX"}


def test_annotations_are_the_world_boxes(synth_av2, av2_world):
    for plan in av2_world.scenes:
        scene = av2_world.scene(plan.index)
        log = log_id(av2_world, plan.index)
        loader = AV2SensorDataLoader(synth_av2 / plan.split, synth_av2 / plan.split)
        for step, ts in enumerate(loader.get_ordered_log_lidar_timestamps(log)):
            city_from_ego = loader.get_city_SE3_ego(log, ts)
            np.testing.assert_allclose(city_from_ego.translation[:2], scene.ego_xy[step], atol=1e-9)
            cuboids = loader.get_labels_at_lidar_timestamp(log, ts).cuboids
            gt = scene.boxes(step).subset(scene.annotated(step))
            assert len(cuboids) == len(gt)
            centres = np.array(
                [city_from_ego.transform_point_cloud(c.xyz_center_m[None])[0] for c in cuboids]
            )
            for c, size, name in zip(gt.center, gt.size, gt.name, strict=True):
                j = np.argmin(np.linalg.norm(centres - c, axis=1))
                assert np.linalg.norm(centres[j] - c) < 1e-6
                assert cuboids[j].category == CATEGORIES[name].av2
                np.testing.assert_allclose(
                    [cuboids[j].width_m, cuboids[j].length_m, cuboids[j].height_m], size
                )


def test_lidar_points_lie_on_the_ground_or_a_box(synth_av2, av2_world):
    plan = av2_world.scenes[0]
    log = log_id(av2_world, plan.index)
    loader = AV2SensorDataLoader(synth_av2 / plan.split, synth_av2 / plan.split)
    for ts in loader.get_ordered_log_lidar_timestamps(log)[::2]:
        sweep = Sweep.from_feather(loader.get_lidar_fpath(log, ts))
        assert sweep.xyz.shape[0] > 5000 and sweep.laser_number.max() == 31
        cuboids = loader.get_labels_at_lidar_timestamp(log, ts).cuboids
        city_from_ego = loader.get_city_SE3_ego(log, ts)
        pts = city_from_ego.transform_point_cloud(sweep.xyz)
        centres = [city_from_ego.transform_point_cloud(c.xyz_center_m[None])[0] for c in cuboids]
        yaws = [np.arctan2(*(city_from_ego.rotation @ c.dst_SE3_object.rotation)[[1, 0], 0]) for c in cuboids]
        sizes = [[c.width_m, c.length_m, c.height_m] for c in cuboids]
        occ = av2_world.occluders_near(plan.location, city_from_ego.translation[:2])
        share = share_on_surfaces(
            pts, centres + list(occ.center), sizes + list(occ.size), yaws + list(occ.yaw), tol=0.12
        )  # float16 coordinates (like real av2 sweeps): 3 cm steps at 32-64 m
        assert share > 0.99


def test_vector_map_is_the_world(synth_av2, av2_world):
    for plan in av2_world.scenes:
        log = log_id(av2_world, plan.index)
        m = ArgoverseStaticMap.from_map_dir(synth_av2 / plan.split / log / "map", build_raster=True)
        loc = av2_world.location(plan.location)
        area = shapely.union_all([shapely.Polygon(d.xyz[:, :2]) for d in m.vector_drivable_areas.values()])
        # the drivable areas are the world's, and cover everything around the log's ego path
        assert area.difference(loc.drivable).area < 1e-3 * area.area
        around = loc.drivable.intersection(
            shapely.LineString(av2_world.scene(plan.index).ego_xy).buffer(60.0)
        )
        assert around.difference(area).area < 1e-3 * around.area
        crossings = [shapely.Polygon(c.polygon[:, :2]) for c in m.vector_pedestrian_crossings.values()]
        assert crossings and all(
            c.is_valid and c.difference(loc.static["ped_crossing"]).area < 0.01 * c.area for c in crossings
        )
        lanes = [shapely.Polygon(ls.polygon_boundary[:, :2]) for ls in m.vector_lane_segments.values()]
        assert lanes and shapely.union_all(lanes).difference(loc.static["lane"]).area < 0.02 * sum(
            p.area for p in lanes
        )
        assert np.all(
            m.raster_ground_height_layer.get_ground_height_at_xy(
                np.array([[*loc.drivable.representative_point().coords[0], 0.0]])
            )
            == 0
        )
