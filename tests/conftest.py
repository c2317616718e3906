import os
import warnings

import pytest

# Tests never touch the network: W&B stays offline whatever the caller's shell says.
os.environ["WANDB_MODE"] = "offline"
os.environ.setdefault("WANDB_SILENT", "true")
warnings.filterwarnings("ignore", message=".*settotalmass.*")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="session")
def root() -> str:
    return ROOT
