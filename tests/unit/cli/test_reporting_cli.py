"""The ``bevlab`` CLI's reporting: the callbacks of the shipped configs and the defaults of a config without
them, one IoU table in the console, no files in the working directory from ``fast_dev_run`` or an evaluation
without logger, and the command that continues a training that a guard stopped."""

from __future__ import annotations

import shlex
import warnings
from pathlib import Path

import yaml

from bevlab.callbacks import IoUTable, SkippedSamples, StoppedEarlyNotice, ValidationPictures
from bevlab.cli.lightning import run_lightning_cli
from bevlab.testing import fit_steps

CONFIGS = Path(__file__).resolve().parents[3] / "configs"
TINY = ["--config", str(CONFIGS / "base.yaml"), "--config", str(CONFIGS / "model/light.yaml"),
        "--config", str(CONFIGS / "data/warped_world.yaml"), "--trainer.accelerator", "cpu",
        "--trainer.enable_progress_bar", "false", "--trainer.enable_model_summary", "false"]  # fmt: skip
KINDS = (IoUTable, ValidationPictures, SkippedSamples, StoppedEarlyNotice)
REPORTING = {f"bevlab.callbacks.{c.__name__}" for c in KINDS}


def _cli(*args: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return run_lightning_cli(list(args))


def _callbacks(path: Path) -> list | None:
    content = yaml.safe_load(path.read_text())
    trainer = content.get("trainer") if isinstance(content, dict) else None
    return trainer.get("callbacks") if isinstance(trainer, dict) else None


def test_every_shipped_config_with_callbacks_lists_the_reporting_callbacks():
    configs = [p for p in sorted(CONFIGS.rglob("*.yaml")) if _callbacks(p) is not None]
    assert {p.relative_to(CONFIGS).as_posix() for p in configs} >= {
        "quickstart.yaml", "base.yaml", "ablate_bev_temp.yaml", "paper_static.yaml",
        "paper_static_object.yaml",
    }  # fmt: skip
    for path in configs:
        if path.name == "predict.yaml":  # an overlay of a trained run's config, for predict: no evaluation
            continue
        listed = {c["class_path"] for c in _callbacks(path)}
        assert listed >= REPORTING, path


def test_a_config_without_them_gets_the_defaults_and_one_with_any_gets_exactly_its_list(tmp_path, capsys):
    cli = fit_steps([CONFIGS / "base.yaml", CONFIGS / "model/light.yaml"], tmp_path / "a")  # callbacks: []
    kinds = [type(c) for c in cli.trainer.callbacks]
    assert all(kinds.count(k) == 1 for k in KINDS)
    assert "BEV IoU [%]" in capsys.readouterr().out
    only = '[{"class_path": "bevlab.callbacks.SkippedSamples"}]'
    cli = fit_steps([CONFIGS / "base.yaml", CONFIGS / "model/light.yaml"], tmp_path / "b",
                    args=["--trainer.callbacks", only])  # fmt: skip
    assert [type(c) for c in cli.trainer.callbacks if type(c).__module__.startswith("bevlab.callbacks")] == [
        SkippedSamples
    ]
    assert "BEV IoU" not in capsys.readouterr().out


def test_no_files_in_the_working_directory_and_one_table_in_the_console(tmp_path, monkeypatch, capsys):
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    cli = _cli("fit", *TINY, "--trainer.fast_dev_run", "true")
    assert cli.trainer.global_step == 1
    assert sorted(work.iterdir()) == []  # no checkpoints/, config.yaml, runs/
    run = tmp_path / "run"
    _cli("fit", *TINY, "--trainer.logger", "false", "--trainer.max_epochs", "1",
         "--trainer.limit_val_batches", "1", "--trainer.default_root_dir", str(run))  # fmt: skip
    assert (run / "config.yaml").is_file() and (run / "checkpoints" / "last.ckpt").is_file()
    assert (run / "val_images" / "epoch000_0.png").is_file()  # no logger: the pictures in default_root_dir
    capsys.readouterr()
    evaluate = ["--config", str(run / "config.yaml"), "--ckpt_path", str(run / "checkpoints" / "last.ckpt"),
                "--trainer.logger", "false"]  # fmt: skip
    _cli("validate", *evaluate)
    out = capsys.readouterr().out
    assert sorted(work.iterdir()) == []  # no config.yaml, no val_images/
    assert out.count("BEV IoU [%]") == 1 and "Validate metric" not in out  # bevlab's table only
    _cli("test", *evaluate, "--verbose", "true")
    out = capsys.readouterr().out
    assert out.count("BEV IoU [%]") == 1 and "Test metric" in out  # Lightning's own table, when asked for
    assert sorted(work.iterdir()) == []


def test_a_training_stopped_by_max_time_prints_the_command_that_continues_it(tmp_path, monkeypatch, capsys):
    import lightning.pytorch.callbacks.timer as timer_module

    run = tmp_path / "run"
    args = ["fit", *TINY, "--trainer.max_epochs", "2", "--trainer.max_time", "00:00:00:45",
            "--trainer.logger", "false", "--trainer.default_root_dir", str(run)]  # fmt: skip
    with monkeypatch.context() as patch:
        clock = iter(range(0, 10**6, 10))  # every reading of the clock is 10 s later
        patch.setattr(timer_module.time, "monotonic", lambda: float(next(clock)))
        cli = _cli(*args)
    planned = 2 * len(cli.datamodule.train_dataloader())
    assert 0 < cli.trainer.global_step < planned
    lines = [line for line in capsys.readouterr().out.splitlines() if line.startswith("Continue it: ")]
    assert len(lines) == 1
    command = shlex.split(lines[0].removeprefix("Continue it: "))
    assert command[:2] == ["bevlab", "fit"] and "00:00:00:45" not in command
    last = str(run / "checkpoints" / "last.ckpt")
    assert command[-4:] == ["--ckpt_path", last, "--trainer.max_time", "null"]
    resumed = _cli(*command[1:])
    assert resumed.trainer.global_step == planned
    assert "planned steps" not in capsys.readouterr().out
