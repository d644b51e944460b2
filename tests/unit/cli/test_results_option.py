"""``bevlab test --results FILE`` writes the task's IoU metrics as JSON, and options given with
``--ckpt_path`` are not replaced by the checkpoint's hyperparameters (a Lightning >= 2.3 default that bevlab
turns off)."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import pytest
import torch

from bevlab.cli.lightning import run_lightning_cli
from bevlab.metrics import read_results

CONFIGS = Path(__file__).resolve().parents[3] / "configs"
TRAINER = [
    "--trainer.accelerator",
    "cpu",
    "--trainer.enable_progress_bar",
    "false",
    "--trainer.enable_model_summary",
    "false",
]


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("run")
    args = [
        "fit",
        "--config",
        str(CONFIGS / "base.yaml"),
        "--config",
        str(CONFIGS / "model/light.yaml"),
        "--config",
        str(CONFIGS / "data/warped_world.yaml"),
        *TRAINER,
        "--trainer.logger",
        "false",
        "--trainer.max_steps",
        "1",
        "--trainer.limit_val_batches",
        "1",
        "--trainer.default_root_dir",
        str(root),
    ]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run_lightning_cli(args)
    return root


def _test(root: Path, *extra: str):
    args = [
        "test",
        "--config",
        str(root / "config.yaml"),
        "--ckpt_path",
        str(root / "checkpoints" / "last.ckpt"),
        *TRAINER,
        "--trainer.logger",
        "false",
        "--trainer.default_root_dir",
        str(root / "test"),
        *extra,
    ]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return run_lightning_cli(args)


def test_results_file_holds_the_logged_test_metrics(trained, tmp_path):
    cli = _test(trained, "--results", str(tmp_path / "r.json"))
    results = read_results(tmp_path / "r.json")
    assert results["stage"] == "test" and results["classes"] == list(cli.model.class_names)
    assert results["samples"] == len(cli.datamodule.test_dataloader().dataset)
    logged = cli.trainer.callback_metrics
    for name in cli.model.class_names:
        value = results["settings"]["fov"]["iou"][name]
        expected = float(logged[f"test/iou_fov/{name}"])
        assert (value is None and math.isnan(expected)) or value == pytest.approx(expected)
    assert results["settings"]["visible"]["means"]["mean"] == pytest.approx(float(logged["test/iou_mean"]))


def test_command_line_model_options_win_over_the_checkpoint(trained):
    cli = _test(
        trained, "--model.init_args.thresholds", "0.3", "--model.init_args.eval_pose_noise_std", "0.7"
    )
    assert torch.allclose(cli.model.thresholds, torch.tensor(0.3))
    assert cli.model.net.pose_noise_std == 0.7


def test_results_is_not_an_option_of_fit(trained):
    with pytest.raises(ValueError, match="--results applies to validate and test"):
        run_lightning_cli(
            [
                "fit",
                "--config",
                str(trained / "config.yaml"),
                "--results",
                "x.json",
                "--trainer.max_steps",
                "0",
            ]
        )
