"""SAC update benchmarks: ours vs TorchRL's published update and a plain-PyTorch one.

Same networks (two hidden layers of 256), batch 256, HalfCheetah sizes, one process,
timed interleaved. The baselines:

- **TorchRL sota** (:class:`_SotaUpdate`): the update of TorchRL's
  ``sota-implementations/sac/sac.py`` as far as torchrl 0.14 allows: ``SACLoss``
  (built by our ``make_sac(loss="torchrl")``: the same networks, ``loss_function="l2"``
  as ours, the rest as the sota script builds it), three Adam
  optimizers grouped by ``group_optimizers``, one backward of the summed losses,
  ``SoftUpdate``, ``loss_td.detach_()`` returned; eager (the sota script's
  ``compile``/``cudagraphs`` options are off by default). No NaN check, no host syncs.
- **plain PyTorch** (:class:`_PlainSAC`): a CleanRL-style update on ``nn.Sequential``
  networks, no TensorDict, one backward; the actor loss reads the critics through
  detached weights (as SAC detaches them), so nothing but the critic loss reaches the
  critics.

Ours is :class:`~fastslow.sac.SACUpdate` on :class:`~fastslow.sac.FastSACLoss` with
fused Adam, as the agents run it (the NaN guard on, metrics not read: the agents read
them once per training call); ``sac/nan_guard`` reports the guard's own cost.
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
from fastslow.sac import SACModules, SACUpdate, make_sac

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


def _rate(step, n: int, warmup: int | None = None) -> float:
    for _ in range(max(5, n // 10) if warmup is None else warmup):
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

    def _q(self, q: nn.Sequential, x: torch.Tensor, detach: bool = False) -> torch.Tensor:
        w: list[tuple[torch.Tensor, torch.Tensor]] = [
            (m.weight, m.bias) for m in q if isinstance(m, nn.Linear)
        ]
        if detach:  # the actor loss does not train the critics
            w = [(a.detach(), b.detach()) for a, b in w]
        for i, (a, b) in enumerate(w):
            x = F.linear(x, a, b)
            x = F.relu(x) if i < len(w) - 1 else x
        return x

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
        q_pi = torch.min(self._q(self.qs[0], xa, True), self._q(self.qs[1], xa, True))
        a_loss = (alpha * logp - q_pi).mean()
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


class _SotaUpdate:
    """TorchRL's ``sota-implementations/sac`` update on TorchRL's ``SACLoss`` (baseline).

    Differs from the script only where the script is not a function of the loss: the
    networks are ours (``make_sac``: the same MLPs, ``TanhNormal``, twin critics) and
    the batch comes from memory, not a replay buffer.
    """

    def __init__(self, sac: SACModules) -> None:
        from torchrl.objectives import group_optimizers

        loss = self.loss = sac.loss
        self.optimizer = group_optimizers(
            torch.optim.Adam(loss.actor_network_params.flatten_keys().values(), lr=3e-4),
            torch.optim.Adam(loss.qvalue_network_params.flatten_keys().values(), lr=3e-4),
            torch.optim.Adam([loss.log_alpha], lr=3e-4),
        )
        self.target_update = sac.target_update

    def __call__(self, batch: TensorDict) -> TensorDict:
        loss_td = self.loss(batch)
        (loss_td["loss_actor"] + loss_td["loss_qvalue"] + loss_td["loss_alpha"]).sum().backward()
        self.optimizer.step()
        self.optimizer.zero_grad(set_to_none=True)
        self.target_update.step()
        return loss_td.detach_()


def _interleaved(steps: dict[str, object], n: int, rounds: int) -> dict[str, float]:
    """Median updates/s of each step, timed in ``rounds`` interleaved rounds of ``n``."""
    rates: dict[str, list[float]] = {k: [] for k in steps}
    for step in steps.values():  # warm-up
        for _ in range(max(5, n // 5)):
            step()  # type: ignore[operator]
    for _ in range(rounds):
        for name, step in steps.items():
            rates[name].append(_rate(step, n, warmup=0))  # type: ignore[arg-type]
    return {k: sorted(v)[len(v) // 2] for k, v in rates.items()}


def _plumbing(quick: bool) -> Result:
    """``sac/plumbing``: one batch drawn and one target update, ours vs TorchRL's."""
    from fastslow.agents.real_data import make_real_buffer
    from fastslow.sac import sample_transitions

    rows = 200 * BS
    buffer = make_real_buffer(1_000_000)
    data = _batch().expand(rows // BS, BS).reshape(-1).clone()
    data.set(keys.OBSERVATION, torch.randn(rows, OBS))
    data.set(keys.COLLECTED_AT, torch.arange(rows))  # every column D_real keeps
    buffer.extend(data)
    low, high = -torch.ones(ACT), torch.ones(ACT)
    fast, ref = make_sac(OBS, low, high), make_sac(OBS, low, high, loss="torchrl")

    def ours() -> None:
        sample_transitions(buffer, BS)
        fast.target_update.step()

    def torchrl() -> None:
        buffer.sample(BS).select(*keys.TRANSITION)
        ref.target_update.step()

    n, rounds = (200, 3) if quick else (1000, 7)
    r = _interleaved({"ours": ours, "torchrl": torchrl}, n, rounds)
    return Result(
        "sac/plumbing",
        "batches/s",
        r["ours"],
        r["torchrl"],
        "TorchRL ReplayBuffer.sample(256).select(...) + SoftUpdate.step()",
        r["ours"] / r["torchrl"],
        f"sample_transitions + FastSoftUpdate.step, {rows} rows in D_real, 256x256 critics; "
        f"median of {rounds} interleaved rounds of {n}",
    )


def run(quick: bool = False) -> list[Result]:
    """The group's entries, timed interleaved in one process.

    ``sac/update`` (vs TorchRL sota), ``sac/update_plain``, ``sac/nan_guard``,
    ``sac/bf16`` (ours under a bfloat16 autocast vs ours in float32), ``sac/plumbing``.
    """
    torch.manual_seed(0)
    n, rounds = (20, 3) if quick else (60, 7)
    batch = _batch()
    low, high = -torch.ones(ACT), torch.ones(ACT)
    ours = SACUpdate(make_sac(OBS, low, high), fused=True)
    bf16 = SACUpdate(make_sac(OBS, low, high), fused=True, autocast=torch.bfloat16)
    unguarded = SACUpdate(make_sac(OBS, low, high), fused=True, nan_check_every=10**9)
    sota = _SotaUpdate(make_sac(OBS, low, high, loss="torchrl"))
    plain = _PlainSAC()
    r = _interleaved(
        {
            "ours": lambda: ours(batch, metrics=False),
            "ours_unguarded": lambda: unguarded(batch, metrics=False),
            "ours_bf16": lambda: bf16(batch, metrics=False),
            "sota": lambda: sota(batch),
            "plain": lambda: plain(batch),
        },
        n,
        rounds,
    )
    note = (
        f"256x256 nets, batch 256; median of {rounds} interleaved rounds of {n}; ours: "
        "FastSACLoss, fused Adam, NaN guard every update"
    )
    plumbing = _plumbing(quick)
    return [
        plumbing,
        Result(
            "sac/update",
            "updates/s",
            r["ours"],
            r["sota"],
            "TorchRL sota-implementations/sac update (SACLoss, grouped Adam, eager)",
            r["ours"] / r["sota"],
            note,
        ),
        Result(
            "sac/update_plain",
            "updates/s",
            r["ours"],
            r["plain"],
            "plain-PyTorch SAC update (same nets, no TensorDict, critics detached in the "
            "actor loss)",
            r["ours"] / r["plain"],
            note,
        ),
        Result(
            "sac/nan_guard",
            "updates/s",
            r["ours"],
            r["ours_unguarded"],
            "ours without the per-update NaN guard",
            r["ours"] / r["ours_unguarded"],
            "the guard's cost: 1 - ratio",
        ),
        Result(
            "sac/bf16",
            "updates/s",
            r["ours_bf16"],
            r["ours"],
            "ours in float32",
            r["ours_bf16"] / r["ours"],
            "sac.precision=bfloat16: hidden-to-hidden GEMMs under autocast, first and last "
            "layers and losses float32; pays only on a CPU with bf16 units (the report's cpu)",
        ),
    ]
