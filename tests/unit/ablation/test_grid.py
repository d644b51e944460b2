"""Grid files: rows, axes, sweeps, paths relative to the grid, and errors that name the file and field."""

from __future__ import annotations

import pytest
import yaml

from bevlab.ablation.grid import GridError, dotted, load_grid, slug


def _write(path, content) -> str:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(content) if not isinstance(content, str) else content)
    return str(path)


@pytest.fixture
def folder(tmp_path):
    for name in ("base.yaml", "ov/a.yaml", "ov/b.yaml", "ov/static.yaml"):
        _write(tmp_path / name, {"trainer": {"max_epochs": 1}})
    return tmp_path


def test_rows_resolve_paths_relative_to_the_grid_and_keep_inline_fragments(folder):
    grid = load_grid(
        _write(
            folder / "grid.yaml",
            {
                "base": ["base.yaml"],
                "seeds": [3, 4],
                "rows": [
                    {"name": "A", "overlays": ["ov/a.yaml"]},
                    {
                        "name": "A+B (x)",
                        "overlays": ["ov/a.yaml", {"model": {"init_args": {"post_mean": True}}}],
                    },
                ],
            },
        )
    )
    assert grid.base == ((folder / "base.yaml").resolve(),)
    assert [r.name for r in grid.rows] == ["A", "A+B (x)"] and grid.seeds == (3, 4)
    assert grid.rows[1].overlays == (
        (folder / "ov/a.yaml").resolve(),
        {"model": {"init_args": {"post_mean": True}}},
    )
    assert grid.rows[1].slug == "a+b_x" and grid.title == "grid"


def test_axes_give_the_product_of_their_values(folder):
    grid = load_grid(
        _write(
            folder / "grid.yaml",
            {
                "base": ["base.yaml"],
                "axes": {
                    "model": {"A": ["ov/a.yaml"], "B": ["ov/b.yaml"]},
                    "setting": {"static": ["ov/static.yaml"]},
                },
            },
        )
    )
    assert [r.name for r in grid.rows] == ["A, static", "B, static"]
    assert grid.rows[1].overlays == ((folder / "ov/b.yaml").resolve(), (folder / "ov/static.yaml").resolve())


def test_sweeps_inline_shorthand_and_file_with_rows(folder):
    _write(
        folder / "sweeps.yaml",
        [
            {"name": "gap", "points": {1: {"data": {"init_args": {"eval_gap": [1, 1]}}}, 2: {"data": {}}}},
        ],
    )
    rows = [{"name": "A", "overlays": []}, {"name": "B", "overlays": []}]
    grid = load_grid(
        _write(folder / "g1.yaml", {"rows": rows, "sweeps": {"file": "sweeps.yaml", "rows": ["B"]}})
    )
    (gap,) = grid.sweeps
    assert [p.x for p in gap.points] == [1.0, 2.0] and gap.rows == ("B",) and gap.label == "gap"
    assert not gap.applies_to(grid.rows[0]) and gap.applies_to(grid.rows[1])
    grid = load_grid(
        _write(
            folder / "g2.yaml",
            {
                "rows": rows,
                "sweeps": [
                    {
                        "name": "noise",
                        "label": "std",
                        "option": "model.init_args.eval_pose_noise_std",
                        "values": [0, 0.5],
                    }
                ],
            },
        )
    )
    (noise,) = grid.sweeps
    assert [(p.x, p.config) for p in noise.points] == [
        (0.0, {"model": {"init_args": {"eval_pose_noise_std": 0}}}),
        (0.5, {"model": {"init_args": {"eval_pose_noise_std": 0.5}}}),
    ]
    assert noise.rows is None and noise.points[1].slug == "0.5"


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (
            {"rows": [{"name": "A", "overlays": ["nope.yaml"]}]},
            r"rows\[0\].overlays\[0\]: nope.yaml does not exist",
        ),
        ({"base": ["missing.yaml"], "rows": [{"name": "A"}]}, "base: missing.yaml does not exist"),
        ({"rows": [{"name": "A"}], "colour": 1}, r"unknown fields \['colour'\]"),
        ({"rows": [{"name": "A"}, {"name": "a"}]}, r"row name 'A' is not unique \(folder 'a'\)"),
        ({"rows": [{"name": "A"}], "axes": {"x": {"A": []}}}, "rows or axes, not both"),
        ({"seeds": [0]}, "no rows"),
        ({"rows": [{"name": "A"}], "seeds": ["x"]}, "seeds must be a list of integers"),
        (
            {
                "rows": [{"name": "A"}],
                "sweeps": [{"name": "s", "rows": ["Z"], "option": "a.b", "values": [1]}],
            },
            r"sweeps\[0\].rows: no rows \['Z'\]",
        ),
        (
            {"rows": [{"name": "A"}], "sweeps": [{"name": "s", "option": "a..b", "values": [1]}]},
            "dotted keys",
        ),
        ({"rows": [{"name": "A"}], "table": {"columns": ["Colour"]}}, "table.columns"),
        (
            {"rows": [{"name": "A"}], "setup": ["synth --out x"]},
            r"setup\[0\] must be a bevlab command as a list",
        ),
    ],
)
def test_bad_grids_are_clear_errors_naming_the_file(folder, content, message):
    path = _write(folder / "bad.yaml", content)
    with pytest.raises(GridError, match=message) as err:
        load_grid(path)
    assert "bad.yaml" in str(err.value)


def test_helpers():
    assert slug("Img+BEV+Temp (ResNet-50)") == "img+bev+temp_resnet-50"
    assert dotted("a.b", 3) == {"a": {"b": 3}}
