"""pytest settings for every test of this repository (bevlab's tests/ and the example plugins' tests)."""

import os

import torch

# CI and our machines run the suite on 2 shared cores: intra-op threads would oversubscribe them (a tiny
# training step goes from 0.1 s to seconds under load). BEVLAB_TEST_THREADS overrides.
torch.set_num_threads(int(os.environ.get("BEVLAB_TEST_THREADS", "1")))
