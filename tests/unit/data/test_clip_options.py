"""The clip options are declared once (ClipDataModule.__init__) and forwarded with **kwargs: every one of them
still reaches both data modules' CLI signatures (with its default and its help from ClipDataModule's
docstring), a config that sets them, and the hyperparameters a checkpoint rebuilds the data module from."""

from __future__ import annotations

import inspect
from pathlib import Path

import docstring_parser
import pytest
import yaml
from jsonargparse import ArgumentParser

from bevlab.cli import main
from bevlab.data import Argoverse2DataModule, NuScenesDataModule
from bevlab.data.clip_datamodule import ClipDataModule

MODULES = [NuScenesDataModule, Argoverse2DataModule]
CLIP_OPTIONS = {
    name: p.default
    for name, p in inspect.signature(ClipDataModule.__init__).parameters.items()
    if name != "self"
}
OWN_DEFAULT = {"image_size"}
"""Declared again by each data module: its default is the dataset's (landscape nuScenes, portrait AV2)."""
ROOT = {NuScenesDataModule: "dataroot", Argoverse2DataModule: "root"}


def _normal(text: str | None) -> str:
    return " ".join((text or "").split())


def _cli_options(cls: type) -> dict:
    parser = ArgumentParser(exit_on_error=False)
    parser.add_class_arguments(cls, "data")
    return {a.dest.removeprefix("data."): a for a in parser._actions if a.dest.startswith("data.")}


def test_the_clip_options_are_declared_in_the_base():
    assert set(CLIP_OPTIONS) == {
        "image_size", "train_num_frames", "train_ref_index", "train_gap", "eval_num_frames", "eval_ref_index",
        "eval_gap", "image_label_stride", "batch_size", "num_workers", "pin_memory", "augment", "jitter",
        "on_bad_sample",
    }  # fmt: skip
    documented = {p.arg_name for p in docstring_parser.parse(ClipDataModule.__doc__).params}
    assert set(CLIP_OPTIONS) <= documented


@pytest.mark.parametrize("cls", MODULES, ids=lambda c: c.__name__)
def test_every_clip_option_is_in_the_cli_signature_with_its_default_and_help(cls):
    options = _cli_options(cls)
    assert sorted(set(CLIP_OPTIONS) - set(options)) == []
    docs = {p.arg_name: p.description for p in docstring_parser.parse(ClipDataModule.__doc__).params}
    for name, default in CLIP_OPTIONS.items():
        if name in OWN_DEFAULT:
            assert options[name].help, name  # the data module's own docstring
            continue
        assert options[name].default == default, name
        assert _normal(options[name].help) == _normal(docs[name]), name


@pytest.mark.parametrize("cls", MODULES, ids=lambda c: c.__name__)
def test_the_hyperparameters_hold_every_clip_option(cls):
    dm = cls(**{ROOT[cls]: "/nowhere"}, train_gap=(2, 2), batch_size=3)
    assert set(CLIP_OPTIONS) <= set(dm.hparams)
    assert dm.hparams["train_gap"] == (2, 2) and dm.hparams["batch_size"] == 3
    assert dm.hparams["eval_gap"] == CLIP_OPTIONS["eval_gap"]  # a default the caller did not pass
    assert dm.hparams[ROOT[cls]] == "/nowhere"


@pytest.mark.parametrize("cls", MODULES, ids=lambda c: c.__name__)
def test_a_config_sets_the_clip_options(cls, tmp_path, capsys):
    configs = Path(__file__).resolve().parents[3] / "configs"
    init_args = {ROOT[cls]: "/nowhere", "image_size": [32, 48], "train_gap": [2, 2], "on_bad_sample": "skip"}
    overlay = tmp_path / "data.yaml"
    data = {"class_path": f"{cls.__module__}.{cls.__name__}", "init_args": init_args}
    overlay.write_text(yaml.safe_dump({"data": data}))
    files = [configs / "base.yaml", configs / "model" / "light.yaml", overlay]
    with pytest.raises(SystemExit) as exit_info:
        main(["fit", *(a for f in files for a in ("--config", str(f))), "--print_config"])
    assert exit_info.value.code in (0, None)
    printed = yaml.safe_load(capsys.readouterr().out)["data"]["init_args"]
    assert set(CLIP_OPTIONS) <= set(printed)
    assert printed["train_gap"] == [2, 2] and printed["on_bad_sample"] == "skip"
    assert printed["image_size"] == [32, 48] and printed["eval_gap"] == list(CLIP_OPTIONS["eval_gap"])
