"""``bevlab synth`` end to end: both formats from the command line, and clear errors."""

from __future__ import annotations

from pathlib import Path

from bevlab.cli import main

SMALL_RUN = [
    "--preset",
    "tiny",
    "--scenes",
    "2",
    "--samples-per-scene",
    "2",
    "--image-size",
    "48",
    "80",
    "--no-progress",
    "--seed",
    "1",
]


def test_synth_nuscenes_and_av2_from_the_command_line(tmp_path: Path, capsys):
    from av2.datasets.sensor.av2_sensor_dataloader import AV2SensorDataLoader
    from nuscenes.nuscenes import NuScenes

    assert (
        main(
            [
                "synth",
                "--format",
                "nuscenes",
                "--out",
                str(tmp_path / "nus"),
                "--version",
                "v1.0-mine",
                *SMALL_RUN,
            ]
        )
        == 0
    )
    nusc = NuScenes("v1.0-mine", str(tmp_path / "nus"), verbose=False)
    assert [s["name"] for s in nusc.scene] == ["scene-5000", "scene-5001"]
    assert (
        main(["synth", "--format", "av2", "--out", str(tmp_path / "av2"), "--workers", "2", *SMALL_RUN]) == 0
    )
    logs = [p.name for split in ("train", "val") for p in (tmp_path / "av2" / split).iterdir()]
    assert len(logs) == 2
    assert AV2SensorDataLoader(tmp_path / "av2" / "train", tmp_path / "av2" / "train").get_log_ids()
    assert "dataset ready" in capsys.readouterr().err


def test_synth_errors_name_the_problem(tmp_path: Path, capsys):
    out = tmp_path / "busy"
    out.mkdir()
    (out / "keep.me").write_text("x")
    assert main(["synth", "--out", str(out), *SMALL_RUN]) == 2
    err = capsys.readouterr().err
    assert str(out) in err and "not empty" in err
    assert main(["synth", "--out", str(tmp_path / "n"), *SMALL_RUN, "--scenes", "0"]) == 2
    assert "invalid scenes" in capsys.readouterr().err
