"""Tiny synthetic datasets, generated once per test session into temporary folders."""

from __future__ import annotations

from pathlib import Path

import pytest

from bevlab.data.synth import build_world, generate

NUSCENES_ARGS = dict(preset="tiny", scenes=4, samples_per_scene=3, seed=3)
AV2_ARGS = dict(preset="tiny", scenes=2, samples_per_scene=2, seed=3)


@pytest.fixture(scope="session")
def synth_nuscenes(tmp_path_factory) -> Path:
    return generate(
        tmp_path_factory.mktemp("synth") / "nuscenes", "nuscenes", progress=False, **NUSCENES_ARGS
    )


@pytest.fixture(scope="session")
def synth_av2(tmp_path_factory) -> Path:
    return generate(tmp_path_factory.mktemp("synth") / "av2", "av2", progress=False, **AV2_ARGS)


@pytest.fixture(scope="session")
def nuscenes_world():
    """The ground truth of ``synth_nuscenes``."""
    args = dict(NUSCENES_ARGS)
    return build_world(args.pop("preset"), args.pop("seed"), **args)


@pytest.fixture(scope="session")
def av2_world():
    args = dict(AV2_ARGS)
    return build_world(args.pop("preset"), args.pop("seed"), **args)


@pytest.fixture(scope="session")
def nusc(synth_nuscenes):
    from nuscenes.nuscenes import NuScenes

    return NuScenes("v1.0-synth", str(synth_nuscenes), verbose=False)
