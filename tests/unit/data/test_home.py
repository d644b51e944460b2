"""bevlab's data home: the one rule for relative data paths (data modules, ``bevlab synth``, ``bevlab
prepare``), its default, and the ablation grids whose setup commands write where their data config reads."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest
import yaml

from bevlab.data.home import data_home, data_lock, data_path, is_cwd_relative
from bevlab.data.nuscenes import default_labels

CONFIGS = Path(__file__).resolve().parents[3] / "configs"


def test_relative_paths_are_in_the_data_home_unless_written_from_here(tmp_path, monkeypatch):
    monkeypatch.setenv("BEVLAB_DATA", str(tmp_path / "home"))
    monkeypatch.chdir(tmp_path)
    assert data_home() == tmp_path / "home"
    assert data_path("synthetic") == tmp_path / "home" / "synthetic"
    assert data_path("a/b-labels/v1.0-synth") == tmp_path / "home" / "a" / "b-labels" / "v1.0-synth"
    assert data_path("./mine") == tmp_path / "mine" and data_path("../up") == tmp_path / ".." / "up"
    assert data_path(".") == tmp_path and data_path("/data/nuscenes") == Path("/data/nuscenes")
    assert data_path("~/d") == Path.home() / "d"
    assert is_cwd_relative("./x") and not is_cwd_relative(Path("./x")) and not is_cwd_relative(".x")
    monkeypatch.setenv("BEVLAB_DATA", "rel")  # a relative home is taken from the working directory
    assert data_home() == tmp_path / "rel"


def test_the_default_home_is_the_user_cache_folder(monkeypatch):
    import platformdirs

    monkeypatch.delenv("BEVLAB_DATA")
    assert data_home() == Path(platformdirs.user_cache_dir("bevlab")).absolute()
    assert data_path("synthetic") == data_home() / "synthetic"


def test_the_lock_lets_one_process_make_a_folder_at_a_time(tmp_path):
    folder = tmp_path / "home" / "synthetic"
    order = []

    def make(name):
        with data_lock(folder):
            order.append(f"{name} in")
            time.sleep(0.2)
            order.append(f"{name} out")

    threads = [threading.Thread(target=make, args=(n,)) for n in "ab"]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert order in (["a in", "a out", "b in", "b out"], ["b in", "b out", "a in", "a out"])
    assert (tmp_path / "home" / ".synthetic.lock").exists() and not folder.exists()


def test_synth_and_prepare_resolve_relative_paths_in_the_data_home(tmp_path, monkeypatch, capsys):
    from bevlab.cli import main

    monkeypatch.setenv("BEVLAB_DATA", str(tmp_path / "home"))
    monkeypatch.chdir(tmp_path)
    tiny = ["--preset", "tiny", "--scenes", "1", "--samples-per-scene", "2", "--no-progress"]
    assert main(["synth", "--out", "world", *tiny]) == 0
    assert (tmp_path / "home" / "world" / "v1.0-synth").is_dir() and not (tmp_path / "world").exists()
    assert main(["synth", "--out", "./here", *tiny]) == 0
    assert (tmp_path / "here" / "v1.0-synth").is_dir()
    args = ["prepare", "nuscenes", "--version", "v1.0-synth", "--no-progress"]
    assert main([*args, "--dataroot", "world", "--out", "world-labels/v1.0-synth"]) == 0
    assert (tmp_path / "home" / "world-labels" / "v1.0-synth" / "manifest.json").is_file()
    capsys.readouterr()
    assert main([*args, "--dataroot", "nowhere", "--out", "x"]) == 2
    assert str(tmp_path / "home" / "nowhere") in capsys.readouterr().err  # the error names where it looked


def test_data_modules_read_where_synth_and_prepare_wrote(tmp_path, monkeypatch):
    from bevlab.data import NuScenesDataModule

    monkeypatch.setenv("BEVLAB_DATA", str(tmp_path / "home"))
    dm = NuScenesDataModule(dataroot="world", labels="world-labels/v1.0-synth")
    assert dm.dataroot == tmp_path / "home" / "world"
    assert dm.labels_dir == tmp_path / "home" / "world-labels" / "v1.0-synth"
    assert NuScenesDataModule(dataroot="world").labels_dir == dm.labels_dir  # the default labels


@pytest.mark.parametrize("grid", sorted((CONFIGS / "ablations").glob("*_cpu.yaml")), ids=lambda p: p.name)
def test_the_cpu_grids_setup_commands_write_where_their_data_config_reads(grid):
    """``synth --out`` and ``prepare --out`` of a grid's setup, and the dataroot of its data config, are all
    relative paths, so all resolve in the data home (the rule of bevlab.data.home)."""
    spec = yaml.safe_load(grid.read_text())
    setup = {cmd[0]: [str(a) for a in cmd] for cmd in spec["setup"]}
    out = setup["synth"][setup["synth"].index("--out") + 1]
    prepare = setup["prepare"]
    option = {prepare[i]: prepare[i + 1] for i in range(2, len(prepare) - 1) if prepare[i].startswith("--")}
    data = [yaml.safe_load((grid.parent / b).read_text()) for b in spec["base"]]
    init_args = next(
        d["data"]["init_args"] for d in data if "data" in d and "dataroot" in d["data"]["init_args"]
    )
    assert not Path(out).is_absolute() and out == option["--dataroot"] == init_args["dataroot"]
    assert Path(option["--out"]) == default_labels(out, option["--version"]) and "labels" not in init_args
    assert init_args["version"] == option["--version"]
