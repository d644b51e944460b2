"""Shared test helpers: paths to the real-data fixtures (tests skip cleanly when they are absent)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
FIXTURES = Path(os.environ.get("BEVLAB_FIXTURES", REPO.parent / "shared" / "fixtures"))


@pytest.fixture(scope="session")
def nuscenes_real_root() -> Path:
    root = FIXTURES / "nuscenes-real"
    if not (root / "v1.0-mini").is_dir():
        pytest.skip(f"real nuScenes fixture not found at {root} (set BEVLAB_FIXTURES)")
    return root


@pytest.fixture(scope="session")
def av2_real_root() -> Path:
    root = FIXTURES / "av2" / "sensor"
    if not root.is_dir():
        pytest.skip(f"real Argoverse 2 fixture not found at {root} (set BEVLAB_FIXTURES)")
    return root
