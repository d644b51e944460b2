"""The exact rasteriser against shapely point-in-polygon tests and hand-built masks."""

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from bevlab.data.labels.rasterise import rasterise_polygons, rasterise_quads
from bevlab.geometry import BEVGrid

GRID = BEVGrid()


def cell_points(grid: BEVGrid) -> tuple[np.ndarray, np.ndarray]:
    z, x = np.meshgrid(
        grid.z_min + grid.resolution * np.arange(grid.height),
        grid.x_min + grid.resolution * np.arange(grid.width),
        indexing="ij",
    )
    return x, z


def shapely_mask(geom, grid: BEVGrid = GRID) -> np.ndarray:
    x, z = cell_points(grid)
    return shapely.contains_xy(geom, x, z)


def assert_equal_off_boundary(got: np.ndarray, geom, grid: BEVGrid = GRID) -> None:
    """Equal to shapely's answer on every cell not within 1e-9 m of the boundary (edge cells follow the
    half-open rule, which shapely does not)."""
    x, z = cell_points(grid)
    shapely.prepare(geom)
    far = np.nan_to_num(shapely.distance(geom.boundary, shapely.points(x, z)), nan=np.inf) > 1e-9
    assert far.mean() > 0.99
    np.testing.assert_array_equal(got[far], shapely_mask(geom, grid)[far])


def rect_cells(x0, x1, z0, z1, grid: BEVGrid = GRID) -> np.ndarray:
    """Cells whose point lies in the open rectangle, by index arithmetic (no geometry library)."""
    x, z = cell_points(grid)
    return (x > x0) & (x < x1) & (z > z0) & (z < z1)


def test_u_shaped_car_park_is_not_filled_convexly():
    # a U: outer 10.1 x 12.1 m, notch 4.1 m wide and 8.1 m deep open towards the camera
    u = shapely.Polygon(
        [
            (-5.05, 10.05),
            (-2.05, 10.05),
            (-2.05, 18.05),
            (2.05, 18.05),
            (2.05, 10.05),
            (5.05, 10.05),
            (5.05, 22.15),
            (-5.05, 22.15),
        ]
    )
    expected = rect_cells(-5.05, 5.05, 10.05, 22.15) & ~rect_cells(-2.05, 2.05, 10.0, 18.05)
    got = rasterise_polygons([u], GRID)
    np.testing.assert_array_equal(got, expected)
    assert not got[rect_cells(-2.0, 2.0, 10.0, 18.0)].any()  # the notch stays empty


def test_polygon_with_a_hole():
    outer = [(-10.1, 5.1), (10.1, 5.1), (10.1, 30.1), (-10.1, 30.1)]
    hole = [(-3.1, 12.1), (3.1, 12.1), (3.1, 20.1), (-3.1, 20.1)]
    got = rasterise_polygons([shapely.Polygon(outer, [hole])], GRID)
    expected = rect_cells(-10.1, 10.1, 5.1, 30.1) & ~rect_cells(-3.1, 3.1, 12.1, 20.1)
    np.testing.assert_array_equal(got, expected)


def test_overlapping_polygons_and_holes_form_the_union():
    a = shapely.Polygon(
        [(-10.1, 5.1), (10.1, 5.1), (10.1, 30.1), (-10.1, 30.1)],
        [[(-3.1, 12.1), (3.1, 12.1), (3.1, 20.1), (-3.1, 20.1)]],
    )
    b = shapely.box(-1.1, 10.1, 1.1, 40.1)  # fills part of a's hole and sticks out
    got = rasterise_polygons([a, shapely.MultiPolygon([b])], GRID)
    np.testing.assert_array_equal(got, shapely_mask(a.union(b)))


def test_cells_on_shared_edges_are_claimed_exactly_once():
    # two boxes that share an edge through cell points: half-open rule, no double count, no gap
    left, right = shapely.box(-5.0, 5.0, 0.0, 10.0), shapely.box(0.0, 5.0, 5.0, 10.0)
    a, b = rasterise_polygons([left], GRID), rasterise_polygons([right], GRID)
    assert not (a & b).any()
    np.testing.assert_array_equal(a | b, rasterise_polygons([shapely.box(-5.0, 5.0, 5.0, 10.0)], GRID))
    assert a.sum() == 20 * 20  # 5 m x 5 m at 0.25 m


def test_polygons_far_outside_and_degenerate_input():
    assert not rasterise_polygons([shapely.box(100, 100, 110, 110)], GRID).any()
    assert not rasterise_polygons([shapely.LineString([(0, 5), (3, 9)]), shapely.Polygon()], GRID).any()
    assert rasterise_polygons([shapely.box(-100, -100, 100, 100)], GRID).all()


def test_quads_match_polygons_in_either_orientation():
    quad = np.array([[1.13, 8.07], [4.91, 9.33], [3.77, 13.52], [-0.11, 12.4]])
    expected = shapely_mask(shapely.Polygon(quad))
    assert expected.sum() > 100
    np.testing.assert_array_equal(rasterise_quads(quad[None], GRID), expected)
    np.testing.assert_array_equal(rasterise_quads(quad[None, ::-1], GRID), expected)
    assert not rasterise_quads(np.zeros((0, 4, 2)), GRID).any()


coords = st.floats(-30, 30, allow_nan=False).map(lambda v: round(v, 3) + 0.0013)


@settings(max_examples=25, deadline=None)
@given(
    st.lists(st.tuples(coords, coords.map(lambda v: v + 25)), min_size=3, max_size=12),
    st.floats(0.5, 6),
    st.floats(-8, 8),
    st.floats(8, 40),
)
def test_random_polygons_match_shapely(points, radius, cx, cz):
    poly = shapely.make_valid(shapely.Polygon(points))
    poly = poly.difference(shapely.Point(cx + 0.0017, cz + 0.0011).buffer(radius, 16))
    coarse = BEVGrid(resolution=0.5)
    assert_equal_off_boundary(rasterise_polygons([poly], coarse), poly, coarse)


@pytest.mark.parametrize(
    "grid", [BEVGrid(-10, 10, 0, 20, 0.5), BEVGrid(-3.5, 7.5, 2, 13, 0.25).extended(2, 1, 3)]
)
def test_other_grids(grid):
    poly = shapely.Polygon(
        [(-2.13, 3.07), (6.91, 4.33), (1.77, 11.52)], [[(1.1, 5.2), (3.3, 5.9), (1.9, 7.7)]]
    )
    assert_equal_off_boundary(rasterise_polygons([poly], grid), poly, grid)
