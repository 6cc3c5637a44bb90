import os

import pytest
import torch

os.environ.setdefault("WANDB_MODE", "offline")
torch.set_num_threads(1)  # tests run in parallel workers; one thread each


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)
