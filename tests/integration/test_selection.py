"""The study protocol end to end on a synthetic world with scene-disjoint train / val / test splits:
checkpoints are selected on val, ``bevlab test`` reports test, and no clip of the reported split can reach
the selection (``bevlab ablate``'s HeldOutSelection refuses a val stage that shares scenes with test)."""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import pytest
import yaml
from lightning.pytorch.callbacks import Callback

from bevlab.cli import main

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
SEEN: dict[str, set[str]] = defaultdict(set)


class ScenesSeen(Callback):
    """Records the scene of every clip each evaluation stage scores (in this process)."""

    def on_validation_batch_start(self, trainer, pl_module, batch, batch_idx, dataloader_idx=0):
        if not trainer.sanity_checking:
            SEEN["val"].update(batch["scene"])

    def on_test_batch_start(self, trainer, pl_module, batch, batch_idx, dataloader_idx=0):
        SEEN["test"].update(batch["scene"])


@pytest.fixture(scope="module")
def split_world(tiny_world, tmp_path_factory) -> tuple[Path, dict]:
    """4 scenes x 4 keyframes of the ``tiny`` preset (2 train, 1 val, 1 test; tests/integration/conftest.py)
    with labels; its data config."""
    from bevlab.data.labels.nuscenes import prepare_nuscenes

    root, labels = tiny_world, tmp_path_factory.mktemp("split") / "labels"
    prepare_nuscenes(root, "v1.0-synth", labels, progress=False)
    split = json.loads((root / "v1.0-synth" / "bevlab_split.json").read_text())
    data = {
        "class_path": "bevlab.data.nuscenes.NuScenesDataModule",
        "init_args": {
            "dataroot": str(root),
            "version": "v1.0-synth",
            "labels": str(labels),
            "image_size": [48, 88],
            "batch_size": 2,
            "eval_num_frames": 2,
            "eval_gap": [1, 1],
            "train_num_frames": 2,
            "train_gap": [1, 1],
        },
    }
    return root, {"split": split, "data": data}


def _fit_args(tmp_path: Path, world: dict, *extra: str) -> list[str]:
    fast = {
        "seed_everything": 0,
        "trainer": {
            "max_epochs": 1,
            "limit_train_batches": 2,
            "logger": False,
            "enable_progress_bar": False,
            "enable_model_summary": False,
            "default_root_dir": str(tmp_path),
        },
        "data": world["data"],
    }
    (tmp_path / "fast.yaml").write_text(yaml.safe_dump(fast))
    configs = [CONFIGS / "base.yaml", CONFIGS / "model/light.yaml", tmp_path / "fast.yaml"]
    return [
        "fit",
        *(a for c in configs for a in ("--config", str(c))),
        '--trainer.callbacks+={"class_path": "bevlab.ablation.HeldOutSelection"}',
        f"--trainer.callbacks+={__name__}.ScenesSeen",
        *extra,
    ]


def test_no_clip_of_the_reported_split_reaches_checkpoint_selection(split_world, tmp_path, capsys):
    from bevlab.ablation import best_checkpoint, read_selection

    _, world = split_world
    val, test = set(world["split"]["val"]), set(world["split"]["test"])
    assert val and test and not val & test
    SEEN.clear()
    assert main(_fit_args(tmp_path, world)) == 0
    assert SEEN["val"] == val  # selection saw every val scene and nothing else
    record = read_selection(tmp_path)
    assert record["selection"] == "best" and record["overlap"] is False
    assert record["monitor"] == ["val/iou_mean"] and set(record["val_scenes"]) == val

    results = tmp_path / "results.json"
    checkpoint = best_checkpoint(tmp_path / "checkpoints")
    test_args = ["test", "--config", str(tmp_path / "config.yaml"), "--ckpt_path", str(checkpoint)]
    assert main([*test_args, "--results", str(results), "--trainer.logger", "false"]) == 0
    assert SEEN["test"] == test and not SEEN["test"] & SEEN["val"]
    reported = json.loads(results.read_text())
    assert reported["split"].startswith("test (NuScenesDataModule") and "1 scene" in reported["split"]
    capsys.readouterr()


def test_selection_on_scenes_that_the_test_reports_is_refused(split_world, tmp_path, capsys):
    _, world = split_world
    test = world["split"]["test"]
    args = _fit_args(tmp_path, world, "--data.init_args.val_scenes", json.dumps(test))
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "bevlab: error:" in err and "shares 1 scene(s) with the reported test" in err
    assert test[0] in err and not (tmp_path / "checkpoints").exists()
