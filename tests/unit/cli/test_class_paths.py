"""A class_path that no installed package provides: one clear message (option, source, close matches),
exit code 2."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import yaml
from lightning import LightningModule

from bevlab.cli import main
from bevlab.cli.class_paths import COMMAND_LINE, find_unresolved, given_config
from bevlab.data.base import BEVDataModule

REPO = Path(__file__).resolve().parents[3]
QUICKSTART = str(REPO / "configs" / "quickstart.yaml")
ROOTS = {"model": LightningModule, "data": BEVDataModule}


def _overlay(tmp_path: Path, content: dict, name: str = "overlay.yaml") -> str:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(content))
    return str(path)


def _component(option: str, value: str) -> dict:
    return {"model": {"init_args": {option: {"class_path": value}}}}


def _fails(args: list[str], capsys) -> str:
    with pytest.raises(SystemExit) as exit_info:
        main(["fit", "--config", QUICKSTART, *args, "--print_config"])
    assert exit_info.value.code == 2
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err and "usage:" not in captured.err
    return captured.err


def test_a_typo_in_an_overlay_names_the_option_the_file_and_the_close_match(tmp_path, capsys):
    overlay = _overlay(tmp_path, _component("aggregator", "MaskedMaxx"))
    err = _fails(["--config", overlay], capsys)
    option = "option model.init_args.aggregator: "
    assert f"{option}no installed package provides the class 'MaskedMaxx' (from {overlay})" in err
    assert "Close matches among the aggregators: MaskedMax (bevlab), MaskedMean (bevlab)." in err
    assert "bevlab plugins" in err


def test_a_class_of_a_package_that_is_not_installed_lists_what_resolves(tmp_path, capsys):
    overlay = _overlay(tmp_path, _component("backbone", "bevlab_vit.VisionTransformer"))
    err = _fails(["--config", overlay], capsys)
    assert "option model.init_args.backbone: no installed package provides the class" in err
    assert "The backbones that resolve: DeepLabV3PlusResNet50 (bevlab), ResNetBackbone (bevlab)" in err


@pytest.mark.parametrize(
    ("args", "option", "match"),
    [
        (
            ["--model.init_args.aggregator.class_path", "bevlab.models.MaskedMeen"],
            "model.init_args.aggregator",
            "MaskedMean (bevlab)",
        ),
        (
            ["--model.init_args.bev_decoder", "ResidualDecoder"],
            "model.init_args.bev_decoder",
            "ResidualBEVDecoder (bevlab)",
        ),
        (["--data.class_path", "NuScenesDataModul"], "data", "NuScenesDataModule (bevlab)"),
        (["--model", "bevlab.tasks.BEVSegmentationTsk"], "model", "BEVSegmentationTask (bevlab)"),
    ],
)
def test_command_line_options(args, option, match, capsys):
    err = _fails(args, capsys)
    assert f"option {option}: " in err and f"(from {COMMAND_LINE})" in err and match in err


def test_other_errors_keep_jsonargparse_s_message(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["fit", "--config", QUICKSTART, "--model.init_args.focal_gamma", "abc", "--print_config"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "focal_gamma" in err and "no installed package provides" not in err


def test_as_a_program_no_traceback(tmp_path):
    overlay = _overlay(tmp_path, _component("aggregator", "AttentionAggregatr"))
    run = subprocess.run(
        [sys.executable, "-m", "bevlab", "fit", "--config", QUICKSTART, "--config", overlay],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env={**os.environ, "BEVLAB_NO_PLUGINS": "1", "PYTHONPATH": str(REPO)},
    )
    assert run.returncode == 2, run.stderr
    assert run.stderr.startswith("bevlab: error: option model.init_args.aggregator: ")
    assert "Traceback" not in run.stderr and len(run.stderr.splitlines()) == 3


def test_nested_components_are_followed_through_type_hints(tmp_path, monkeypatch):
    (tmp_path / "fake_wrapping_backbone.py").write_text(
        textwrap.dedent("""
        from bevlab.models.base import Backbone

        class WrappingBackbone(Backbone):
            def __init__(self, inner: Backbone, scale: float = 1.0):
                super().__init__()
                self.inner = inner
    """)
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    inner = {
        "class_path": "fake_wrapping_backbone.WrappingBackbone",
        "init_args": {"inner": {"class_path": "ResNetBackbon"}},
    }
    overlay = _overlay(tmp_path, {"model": {"init_args": {"backbone": inner}}})
    found = find_unresolved(["fit", "--config", QUICKSTART, "-c", overlay], ROOTS)
    assert [(u.option, u.value, u.source, u.point) for u in found] == [
        ("model.init_args.backbone.init_args.inner", "ResNetBackbon", overlay, "backbones")
    ]
    assert found[0].matches[0].name == "ResNetBackbone"
    assert find_unresolved(["fit", "--config", QUICKSTART], ROOTS) == []
    sys.modules.pop("fake_wrapping_backbone", None)


def test_given_config_composes_files_and_options_in_order(tmp_path):
    a = _overlay(tmp_path, {"model": {"init_args": {"aggregator": {"class_path": "A"}}}}, "a.yaml")
    b = _overlay(tmp_path, {"model": {"init_args": {"aggregator": {"class_path": "B"}}}}, "b.yaml")
    tree, sources = given_config(
        ["fit", f"--config={a}", "--config", "b.yaml", "--trainer.fast_dev_run", "true"], cwd=tmp_path
    )
    assert tree["model"]["init_args"]["aggregator"]["class_path"] == "B"
    assert sources[("model", "aggregator", "class_path")] == "b.yaml" and a
    assert tree["trainer"]["fast_dev_run"] is True
    tree, sources = given_config(["fit", "--config", b, "--model.init_args.aggregator", "C"])
    assert (
        tree["model"]["init_args"]["aggregator"] == "C" and sources[("model", "aggregator")] == COMMAND_LINE
    )
