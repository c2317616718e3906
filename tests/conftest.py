import os
import warnings

import pytest

# Tests never touch the network: W&B stays offline whatever the caller's shell says.
os.environ["WANDB_MODE"] = "offline"
os.environ.setdefault("WANDB_SILENT", "true")
warnings.filterwarnings("ignore", message=".*settotalmass.*")

# Under pytest-xdist (``-n``) the cores are shared out: each worker, and every process a
# test starts (inheriting these variables), gets cores // workers torch threads, so two
# workers on two cores do not fight over four threads.
_WORKERS = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
if _WORKERS > 1:
    _threads = str(max(1, (os.cpu_count() or 1) // _WORKERS))
    os.environ["OMP_NUM_THREADS"] = os.environ["MKL_NUM_THREADS"] = _threads
    import torch

    torch.set_num_threads(int(_threads))

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="session")
def root() -> str:
    return ROOT
