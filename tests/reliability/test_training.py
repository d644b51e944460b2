"""Training loses nothing (issue 9: training): a NaN loss stops the run and keeps the last good checkpoint; a
killed run resumed from ``last.ckpt`` ends exactly like an uninterrupted one (step, weights, optimiser and
scheduler state); two runs with the same seed give the same metrics on CPU."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from bevlab.cli import main
from bevlab.cli.lightning import run_lightning_cli
from tests.reliability.conftest import fit_config

REPO = Path(__file__).resolve().parents[2]
CHECKPOINTS = {
    "class_path": "lightning.pytorch.callbacks.ModelCheckpoint",
    "init_args": {"save_last": True, "save_top_k": -1, "filename": "{epoch}-{step}"},
}
EPOCHS = {"max_epochs": 3, "limit_train_batches": 2, "limit_val_batches": 1, "callbacks": [CHECKPOINTS]}


def _fit(args: list[str]):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return run_lightning_cli(["fit", *args])


def _state(ckpt: Path) -> dict:
    return torch.load(ckpt, map_location="cpu", weights_only=True)


def _assert_same_training_state(a: dict, b: dict) -> None:
    assert (a["global_step"], a["epoch"]) == (b["global_step"], b["epoch"])
    assert a["state_dict"].keys() == b["state_dict"].keys()
    for key in a["state_dict"]:
        assert torch.equal(a["state_dict"][key], b["state_dict"][key]), key
    assert a["lr_schedulers"] == b["lr_schedulers"]
    states = (a["optimizer_states"][0]["state"].values(), b["optimizer_states"][0]["state"].values())
    for sa, sb in zip(*states, strict=True):
        assert torch.equal(sa["momentum_buffer"], sb["momentum_buffer"])


def test_nan_loss_stops_the_run_and_keeps_the_last_good_checkpoint(data, tmp_path, monkeypatch, capsys):
    from bevlab.losses import BEVSegmentationLoss

    good = BEVSegmentationLoss.forward
    calls = {"train": 0}

    def poisoned(self, out, batch):
        terms = good(self, out, batch)
        if torch.is_grad_enabled():
            calls["train"] += 1
            if calls["train"] == 3:  # the third training step
                terms = {**terms, "loss": terms["loss"] * float("nan")}
        return terms

    monkeypatch.setattr(BEVSegmentationLoss, "forward", poisoned)
    every_step = {**CHECKPOINTS, "init_args": {**CHECKPOINTS["init_args"], "every_n_train_steps": 1}}
    trainer = {"max_steps": 6, "limit_val_batches": 0, "callbacks": [every_step]}
    code = main(["fit", *fit_config(tmp_path, data, trainer)])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert "train/loss: the training loss is not finite at step 2" in err and "last.ckpt" in err
    last = _state(tmp_path / "run" / "checkpoints" / "last.ckpt")
    assert last["global_step"] == 2  # written after step 2, not overwritten by the NaN step
    assert all(torch.isfinite(v).all() for v in last["state_dict"].values() if v.is_floating_point())


def test_same_seed_same_metrics_and_killed_run_resumes_to_the_same_state(data, tmp_path):
    runs = {name: tmp_path / name for name in ("a", "b", "killed")}
    for path in runs.values():
        path.mkdir()
    metrics = {}
    for name in ("a", "b"):
        cli = _fit(fit_config(runs[name], data, EPOCHS))
        metrics[name] = {k: float(v) for k, v in cli.trainer.callback_metrics.items()}
    assert metrics["a"].keys() == metrics["b"].keys() and "val/iou_mean" in metrics["a"]
    np.testing.assert_array_equal(list(metrics["a"].values()), list(metrics["b"].values()))  # NaN == NaN
    final_a = _state(runs["a"] / "run" / "checkpoints" / "last.ckpt")
    _assert_same_training_state(final_a, _state(runs["b"] / "run" / "checkpoints" / "last.ckpt"))

    # the same run in a subprocess, killed (SIGKILL) once its first epoch's checkpoint is on disk
    args = fit_config(runs["killed"], data, EPOCHS)
    checkpoints = runs["killed"] / "run" / "checkpoints"
    env = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "bevlab", "fit", *args], cwd=REPO, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)  # fmt: skip
    deadline = time.monotonic() + 120
    while not (checkpoints / "last.ckpt").is_file():  # written after the epoch's own checkpoint
        assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
        assert time.monotonic() < deadline, "the subprocess wrote no checkpoint"
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    killed_at = _state(checkpoints / "last.ckpt")["global_step"]
    assert killed_at < final_a["global_step"], "the run finished before it was killed"
    cli = _fit([*args, "--ckpt_path", str(checkpoints / "last.ckpt")])
    assert cli.trainer.global_step == final_a["global_step"]
    _assert_same_training_state(final_a, _state(checkpoints / "last.ckpt"))


@pytest.mark.parametrize("policy", ["skip"])
def test_skipped_samples_are_summed_at_the_end_of_the_epoch(data, tmp_path, policy, caplog):
    import logging

    image = sorted((data / "samples" / "CAM_FRONT").glob("scene-0001__*.jpg"))[0]
    image.write_bytes(b"not a jpeg")
    with caplog.at_level(logging.WARNING, logger="bevlab"):
        _fit(fit_config(tmp_path, data, {"max_epochs": 1, "limit_val_batches": 0}, on_bad_sample=policy))
    assert "skipping bad sample" in caplog.text and str(image.absolute()) in caplog.text
    assert "train epoch 0: " in caplog.text
    assert "bad sample(s) were skipped (on_bad_sample=skip)" in caplog.text


def test_epoch_shuffle_depends_on_seed_and_epoch_only():
    from bevlab.data.clip_dataset import EpochShuffle

    a, b = EpochShuffle(20, seed=5), EpochShuffle(20, seed=5)
    first = list(a)
    a.set_epoch(1)
    assert list(a) != first and sorted(i for i, _ in a) == list(range(20))
    b.set_epoch(1)
    assert list(b) == list(a)  # a fresh sampler at epoch 1 (a resumed run) draws the same
    assert list(EpochShuffle(20, seed=5, epoch_of=lambda: 1)) == list(a)  # the trainer's epoch wins
    assert list(EpochShuffle(20, seed=6)) != first


def test_a_bad_sample_in_a_worker_process_is_one_line_naming_the_file(data, tmp_path, capsys):
    images = sorted((data / "samples" / "CAM_FRONT").glob("scene-0001__*.jpg"))  # every training image
    for image in images:
        image.unlink()
    code = main(["fit", *fit_config(tmp_path, data, {"max_steps": 1, "limit_val_batches": 0}, num_workers=1)])
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if line.startswith("bevlab: error: ")]
    assert code == 2 and "Traceback" not in err and len(errors) == 1
    named = [i for i in images if errors[0].startswith(f"bevlab: error: {i.absolute()}: camera image does")]
    assert len(named) == 1, err
