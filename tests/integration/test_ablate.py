"""``bevlab ablate`` end to end with real subprocesses: a grid of two tiny runs (the warped world, one
training step) and a broken one gives results.csv and results.md; the numbers are the runs' own test
results; a resumed grid starts nothing. About 30 s on 2 idle cores (six Python start-ups), so it is ``slow``;
the runner's logic is covered in CI by tests/unit/ablation/test_runner.py with a fake bevlab."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
import yaml

from bevlab.cli import main

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


@pytest.mark.slow
def test_a_tiny_grid_end_to_end(tmp_path, capsys):
    fast = {
        "trainer": {
            "accelerator": "cpu",
            "max_steps": 1,
            "limit_val_batches": 1,
            "enable_model_summary": False,
        },
        "data": {"init_args": {"train_clips": 2, "val_clips": 2}},
    }
    grid = {
        "title": "Tiny ablation",
        "base": [str(CONFIGS / p) for p in ("base.yaml", "model/light.yaml", "data/warped_world.yaml")]
        + ["fast.yaml"],
        "seeds": [0],
        "rows": [
            {"name": "BEV", "overlays": [str(CONFIGS / "ablations/components/bev.yaml")]},
            {"name": "Img+BEV+Temp", "overlays": [str(CONFIGS / "ablations/components/img_bev_temp.yaml")]},
            {
                "name": "Broken",
                "overlays": [{"model": {"init_args": {"aggregator": {"class_path": "no.Such"}}}}],
            },
        ],
        "sweeps": [
            {
                "name": "noise",
                "rows": ["Img+BEV+Temp"],
                "option": "model.init_args.eval_pose_noise_std",
                "values": [0.0, 2.0],
            }
        ],  # 0.0 is the run's own setting: its main test, not run again
    }
    (tmp_path / "fast.yaml").write_text(yaml.safe_dump(fast))
    (tmp_path / "grid.yaml").write_text(yaml.safe_dump(grid, sort_keys=False))
    out = tmp_path / "out"
    args = [
        "ablate",
        "--grid",
        str(tmp_path / "grid.yaml"),
        "--out",
        str(out),
        "--parallel",
        "2",
        "--no-progress",
    ]
    assert main(args) == 1  # the broken row failed; the others finished

    rows = {r["row"]: r for r in csv.DictReader(open(out / "results.csv"))}
    assert rows["BEV"]["status"] == rows["Img+BEV+Temp"]["status"] == "done"
    assert rows["Broken"]["status"] == "failed (fit)" and "No module named 'no'" in rows["Broken"]["error"]
    assert (rows["BEV"]["Image"], rows["BEV"]["Temp"], rows["Img+BEV+Temp"]["Temp"]) == (
        "False",
        "False",
        "True",
    )
    for name in ("BEV", "Img+BEV+Temp"):  # the table's numbers are the run's own test results
        results = json.loads((Path(rows[name]["folder"]) / "eval" / "test" / "results.json").read_text())
        assert float(rows[name]["4-Mean"]) == round(results["settings"]["visible"]["means"]["4-Mean"], 6)
        assert Path(rows[name]["checkpoint"]).is_file()
    sweeps = list(csv.DictReader(open(out / "sweeps.csv")))
    assert [(s["x"], s["status"]) for s in sweeps] == [("0", "done"), ("2", "done")]
    md = (out / "results.md").read_text()
    assert "| drivable | crossing | walkway | carpark | 4-Mean |" in md and "| Broken (0 of 1 seeds) |" in md

    log = out / "bev" / "seed0" / "fit.log"
    stamp = log.stat().st_mtime_ns
    assert main([*args, "--resume", "--rows", "BEV", "Img+BEV+Temp"]) == 0  # nothing left to run for them
    assert log.stat().st_mtime_ns == stamp
    assert "trained (kept)" in capsys.readouterr().err
