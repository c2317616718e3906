"""SAC update benchmarks: ours vs TorchRL's reference eager update and a plain-PyTorch one.

Same networks (two hidden layers of 256), batch 256, HalfCheetah sizes. "TorchRL
reference" is the ``sota-implementations/sac`` update: ``SACLoss`` + three Adam
optimizers, eager. "Plain PyTorch" is a CleanRL-style SAC update on ``nn.Sequential``
networks with no TensorDict, written here only as a baseline.
"""

from __future__ import annotations

import copy
import time

import torch
import torch.nn.functional as F
from tensordict import TensorDict
from torch import nn

from fastslow import keys
from fastslow.bench.common import Result
from fastslow.sac import SACUpdate, make_sac

__all__ = ["run"]

OBS, ACT, BS = 17, 6, 256


def _batch() -> TensorDict:
    return TensorDict(
        {
            keys.OBSERVATION: torch.randn(BS, OBS),
            keys.ACTION: torch.rand(BS, ACT) * 2 - 1,
            keys.NEXT: {
                keys.OBSERVATION: torch.randn(BS, OBS),
                keys.REWARD: torch.randn(BS, 1),
                keys.DONE: torch.zeros(BS, 1, dtype=torch.bool),
                keys.TERMINATED: torch.zeros(BS, 1, dtype=torch.bool),
            },
        },
        [BS],
    )


def _rate(step, n: int) -> float:
    for _ in range(max(5, n // 10)):
        step()
    start = time.perf_counter()
    for _ in range(n):
        step()
    return n / (time.perf_counter() - start)


def _mlp(i: int, o: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(i, 256), nn.ReLU(), nn.Linear(256, 256), nn.ReLU(), nn.Linear(256, o)
    )


class _PlainSAC:
    """A plain-PyTorch SAC update (baseline only)."""

    def __init__(self) -> None:
        self.actor = _mlp(OBS, 2 * ACT)
        self.qs = [_mlp(OBS + ACT, 1) for _ in range(2)]
        self.targets = [copy.deepcopy(q) for q in self.qs]
        self.log_alpha = torch.zeros(1, requires_grad=True)
        self.target_entropy = -float(ACT)
        self.a_opt = torch.optim.Adam(self.actor.parameters(), lr=3e-4)
        self.q_opt = torch.optim.Adam([p for q in self.qs for p in q.parameters()], lr=3e-4)
        self.al_opt = torch.optim.Adam([self.log_alpha], lr=3e-4)

    def _pi(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        loc, raw = self.actor(obs).chunk(2, -1)
        std = F.softplus(raw) + 1e-4
        u = loc + std * torch.randn_like(loc)
        a = torch.tanh(u)
        logp = (
            torch.distributions.Normal(loc, std).log_prob(u) - torch.log1p(-a.pow(2) + 1e-6)
        ).sum(-1, keepdim=True)
        return a, logp

    def __call__(self, b: TensorDict) -> None:
        obs, act = b[keys.OBSERVATION], b[keys.ACTION]
        nobs, rew = b[keys.NEXT, keys.OBSERVATION], b[keys.NEXT, keys.REWARD]
        alpha = self.log_alpha.exp().detach()
        with torch.no_grad():
            na, nlogp = self._pi(nobs)
            x = torch.cat([nobs, na], -1)
            tq = torch.min(self.targets[0](x), self.targets[1](x)) - alpha * nlogp
            y = rew + 0.99 * tq
        x = torch.cat([obs, act], -1)
        q_loss = sum(F.mse_loss(q(x), y) for q in self.qs)
        a, logp = self._pi(obs)
        xa = torch.cat([obs, a], -1)
        a_loss = (alpha * logp - torch.min(self.qs[0](xa), self.qs[1](xa))).mean()
        al_loss = -(self.log_alpha * (logp.detach() + self.target_entropy)).mean()
        for opt in (self.a_opt, self.q_opt, self.al_opt):
            opt.zero_grad(set_to_none=True)
        (q_loss + a_loss + al_loss).backward()
        for opt in (self.a_opt, self.q_opt, self.al_opt):
            opt.step()
        with torch.no_grad():
            for q, t in zip(self.qs, self.targets, strict=True):
                for p, tp in zip(q.parameters(), t.parameters(), strict=True):
                    tp.lerp_(p, 0.005)


def run(quick: bool = False) -> list[Result]:
    """``sac/update`` and ``sac/update_plain``."""
    torch.manual_seed(0)
    n = 50 if quick else 300
    batch = _batch()
    low, high = -torch.ones(ACT), torch.ones(ACT)
    ours = SACUpdate(make_sac(OBS, low, high), fused=True)
    reference = SACUpdate(make_sac(OBS, low, high))  # SACLoss + Adam, eager: the sota loop
    plain = _PlainSAC()
    r_ours = _rate(lambda: ours(batch), n)
    r_ref = _rate(lambda: reference(batch), n)
    r_plain = _rate(lambda: plain(batch), n)
    return [
        Result(
            "sac/update",
            "updates/s",
            r_ours,
            r_ref,
            "TorchRL reference update (SACLoss + Adam, eager, sota-implementations/sac)",
            r_ours / r_ref,
            "256x256 nets, batch 256; ours: fused Adam",
        ),
        Result(
            "sac/update_plain",
            "updates/s",
            r_ours,
            r_plain,
            "plain-PyTorch SAC update (same nets, no TensorDict)",
            r_ours / r_plain,
            "256x256 nets, batch 256",
        ),
    ]
