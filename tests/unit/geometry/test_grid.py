import pytest
import torch

from bevlab.geometry import BEVGrid, resample_bev


def test_default_grid_is_the_pon_grid():
    g = BEVGrid()
    assert g.shape == (196, 200)
    assert g.x_coords()[0] == -25.0 and g.x_coords()[-1] == 24.75
    assert g.z_coords()[0] == 1.0 and g.z_coords()[-1] == 49.75
    pts = g.cell_points()
    assert pts.shape == (196, 200, 3)
    # row i is depth z = 1 + 0.25 i, column j is x = -25 + 0.25 j
    assert pts[10, 7].tolist() == [-25 + 0.25 * 7, 1 + 0.25 * 10, 1.0]


def test_bad_extent_is_a_clear_error():
    with pytest.raises(ValueError, match="not a multiple of the resolution"):
        BEVGrid(x_min=-25, x_max=25.1, resolution=0.25)
    with pytest.raises(ValueError, match="must be greater"):
        BEVGrid(z_min=50, z_max=1)
    with pytest.raises(ValueError, match="resolution must be > 0"):
        BEVGrid(resolution=0)


def test_stride_grid_cells_sit_at_group_centres():
    g = BEVGrid()
    g4 = g.at_stride(4)
    assert g4.shape == (49, 50)
    fine_x = g.x_coords().reshape(50, 4).mean(dim=1)
    fine_z = g.z_coords().reshape(49, 4).mean(dim=1)
    assert torch.allclose(g4.x_coords(), fine_x) and torch.allclose(g4.z_coords(), fine_z)
    with pytest.raises(ValueError, match="not divisible by 8"):
        g.at_stride(8)


def test_extended_grid_and_window():
    g = BEVGrid()
    e = g.extended(12, 12, 12, multiple=8)
    assert e.shape[0] % 8 == 0 and e.shape[1] % 8 == 0
    assert e.x_min == -37 and e.z_min == -11 and e.x_max >= 37 and e.z_max >= 62
    rows, cols = e.window_of(g)
    assert torch.equal(e.x_coords()[cols], g.x_coords()) and torch.equal(e.z_coords()[rows], g.z_coords())
    rows4, cols4 = e.at_stride(4).window_of(g.at_stride(4))
    assert (rows4.stop - rows4.start, cols4.stop - cols4.start) == (49, 50)


def test_odd_grids_work():
    g = BEVGrid(x_min=-10, x_max=10.5, z_min=0.5, z_max=30, resolution=0.5)
    assert g.shape == (59, 41)
    e = g.extended(4, 3, 5, multiple=8)
    assert e.shape[0] % 8 == 0 and e.shape[1] % 8 == 0
    e.window_of(g)


def test_resample_bev_crops_and_upsamples_exactly():
    g = BEVGrid()
    e = g.extended()
    e4 = e.at_stride(4)
    # a field linear in the metric coordinates is reproduced exactly by bilinear resampling
    pts = e4.cell_points().permute(2, 0, 1)[None, :2].float()
    out = resample_bev(pts, e4, g)
    expect = g.cell_points().permute(2, 0, 1)[None, :2].float()
    assert out.shape == (1, 2, 196, 200)
    assert torch.allclose(out, expect, atol=1e-4)
