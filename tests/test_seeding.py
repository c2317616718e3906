"""One seed fixes torch, numpy and the env: the same seed gives the same trajectory."""

import torch
from torchrl.envs.utils import RandomPolicy

from fastslow.config import EnvConfig, ShiftConfig
from fastslow.envs import make_env
from fastslow.seeding import seed_everything


def trajectory(seed: int):
    seed_everything(seed)
    env = make_env(EnvConfig(shifts=[ShiftConfig(at_step=100, gravity=5.0)]), seed=seed)
    return env.rollout(300, RandomPolicy(env.action_spec), break_when_any_done=False)


def test_same_seed_same_trajectory() -> None:
    a, b = trajectory(3), trajectory(3)
    assert torch.equal(a["action"], b["action"])
    assert torch.equal(a["next", "observation"], b["next", "observation"])
    assert torch.equal(a["next", "reward"], b["next", "reward"])


def test_different_seed_different_trajectory() -> None:
    a, b = trajectory(3), trajectory(4)
    assert not torch.equal(a["action"], b["action"])
    assert not torch.equal(a["observation"][0], b["observation"][0])  # reset noise differs
