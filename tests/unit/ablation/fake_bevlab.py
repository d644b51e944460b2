"""A stand-in for ``python -m bevlab fit/test`` in the runner's tests (runs in milliseconds, no torch).

Called as ``python fake_bevlab.py -m bevlab fit|test --config ... [--ckpt_path C] [--results R] ...``.
fit: merges the configs (plainly), writes ``config.yaml`` and copies ``$FAKE_CKPT`` into ``checkpoints/`` as
``last.ckpt`` and ``best.ckpt``; exits 1 with a traceback-like line when a config says ``fail: true``.
test: writes a results file whose drivable-area IoU is the config's ``score`` (+ the pose-noise std), and
appends the command to ``$FAKE_CALLS``.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
from pathlib import Path

import yaml


def merge(a: dict, b: dict) -> dict:
    out = dict(a)
    for k, v in b.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def main(argv: list[str]) -> int:
    assert argv[:2] == ["-m", "bevlab"], argv
    command, args = argv[2], argv[3:]
    with open(os.environ["FAKE_CALLS"], "a") as f:
        f.write(
            json.dumps({"command": command, "args": args, "threads": os.environ.get("OMP_NUM_THREADS")})
            + "\n"
        )
    config: dict = {}
    options = {}
    i = 0
    while i < len(args):
        if "=" in args[i]:  # --option=value (e.g. --trainer.callbacks+={...})
            key, value = args[i].split("=", 1)
            i += 1
        else:
            key, value = args[i], args[i + 1]
            i += 2
        if key == "--config":
            config = merge(config, yaml.safe_load(Path(value).read_text()) or {})
        else:
            options[key] = value
    if config.get("fail"):
        print("Traceback (most recent call last):\nValueError: this run is broken on purpose")
        return 1
    if command == "fit":
        root = Path(config["trainer"]["default_root_dir"])
        (root / "checkpoints").mkdir(parents=True, exist_ok=True)
        (root / "config.yaml").write_text(yaml.safe_dump(config))
        for name in ("last.ckpt", "best.ckpt"):
            shutil.copy(os.environ["FAKE_CKPT"], root / "checkpoints" / name)
        return 0
    noise = (config.get("model") or {}).get("init_args", {}).get("eval_pose_noise_std", 0.0)
    score = config.get("score", 0.5) + noise
    means = {"mean": score, "4-Mean": score, "7-Mean": score}
    setting = {
        "iou": {"drivable_area": score, "carpark": None},
        "means": means,
        "gt_cells": {"drivable_area": 9},
    }
    results = {
        "format": "bevlab-iou-results/1",
        "stage": "test",
        "split": "test (fake)",
        "classes": ["drivable_area", "carpark"],
        "samples": 7,
        "settings": {"visible": setting, "fov": setting},
    }
    Path(options["--results"]).write_text(json.dumps(results))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
