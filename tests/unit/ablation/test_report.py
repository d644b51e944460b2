"""What results.md says: components read from a saved config, mean ± std over seeds, the paper's means."""

from __future__ import annotations

import statistics

from bevlab.ablation.report import backbone_label, component_table, components, mean_columns


def _saved(image_branch, aggregator: str, bev_decoder, post_mean: bool = False) -> dict:
    """The parts of a config.yaml that LightningCLI saves which the table reads."""
    return {
        "trainer": {"max_epochs": 3},
        "model": {
            "class_path": "bevlab.tasks.BEVSegmentationTask",
            "init_args": {
                "backbone": {
                    "class_path": "bevlab.models.ResNetBackbone",
                    "init_args": {"name": "resnet50", "stages": 4},
                },
                "image_branch": image_branch,
                "aggregator": {"class_path": aggregator},
                "bev_decoder": bev_decoder,
                "post_mean": post_mean,
            },
        },
        "data": {
            "init_args": {
                "image_size": [96, 176],
                "train_num_frames": 3,
                "eval_num_frames": 5,
                "eval_gap": [3, 3],
            }
        },
    }


def test_components_come_from_the_saved_config():
    branch = {"class_path": "bevlab.models.StaticObjectImageBranch", "init_args": {"channels": 32}}
    decoder = {"class_path": "bevlab.models.ResidualBEVDecoder"}
    c = components(_saved(branch, "bevlab.models.MaskedMean", decoder))
    assert (c["Image"], c["BEV"], c["Temp"], c["Post"]) == (True, True, True, False)
    assert (c["Backbone"], c["aggregator"], c["image_size"], c["eval_gap"]) == (
        "resnet50",
        "MaskedMean",
        "96x176",
        "3-3",
    )
    c = components(_saved(None, "bevlab.models.ReferenceOnly", None, post_mean=True))
    assert (c["Image"], c["BEV"], c["Temp"], c["Post"]) == (False, False, False, True)
    assert backbone_label({"class_path": "bevlab.models.DeepLabV3PlusResNet50"}) == "DeepLabV3+ ResNet-50"
    assert backbone_label({"class_path": "my.Plugin"}) == "Plugin"


def _record(row: str, seed: int, value: float, **extra) -> dict:
    return {
        "row": row,
        "seed": seed,
        "status": "done",
        "BEV": True,
        "iou/car": value,
        "14-Mean": value,
        **extra,
    }


def test_seeds_give_mean_and_sample_std_and_the_best_is_bold():
    records = [_record("A", 0, 0.10), _record("A", 1, 0.14), _record("B", 0, 0.30), _record("B", 1, 0.20)]
    records.append({"row": "C", "seed": 0, "status": "failed (fit)"})
    records.append({"row": "C", "seed": 1, "status": "failed (fit)"})
    assert mean_columns(records) == ["14-Mean"]
    table = component_table(records, ["A", "B", "C"], ["BEV"], "visible").splitlines()
    assert table[0] == "| row | BEV | car | Mean |"
    std_a = 100 * statistics.stdev([0.10, 0.14])
    assert table[2] == f"| A | ✓ | 12.0 ± {std_a:.1f} | 12.0 ± {std_a:.1f} |"
    assert table[3].startswith("| B | ✓ | **25.0 ± 7.1** |")
    assert table[4] == "| C (0 of 2 seeds) |  | n/a | n/a |"


def test_static_setting_shows_4_and_7_mean():
    assert mean_columns([{"4-Mean": 0.1, "7-Mean": 0.2, "mean": 0.2}]) == ["4-Mean", "7-Mean"]
    assert mean_columns([{"mean": 0.2}]) == ["mean"]
