"""pytest settings for every test of this repository (bevlab's tests/ and the example plugins' tests)."""

import os

import pytest
import torch

# CI and our machines run the suite on 2 shared cores: intra-op threads would oversubscribe them (a tiny
# training step goes from 0.1 s to seconds under load). BEVLAB_TEST_THREADS overrides.
torch.set_num_threads(int(os.environ.get("BEVLAB_TEST_THREADS", "1")))


@pytest.fixture(autouse=True, scope="session")
def _private_data_home(tmp_path_factory):
    """Every test sees an empty data home of its session (``BEVLAB_DATA``, :mod:`bevlab.data.home`): nothing
    is read from or generated into the user's cache folder, and subprocesses inherit it."""
    home = tmp_path_factory.mktemp("bevlab-data-home")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("BEVLAB_DATA", str(home))
        yield home
