"""Every SAC-update variant we tried against TorchRL's reference update, in one process.

    python benchmarks/sac_variants.py [THREADS]

Same networks (256 x 256), batch and HalfCheetah sizes as ``fastslow bench --only sac``.
The variants are timed interleaved (6 rounds of 60 updates each, after a warm-up) and
reported as the median updates/s and the ratio to the reference, as a Markdown table:
the numbers behind "What bounds it" in docs/performance.md (SAC).
"""

from __future__ import annotations

import statistics
import sys
import time
from collections.abc import Callable

import torch

from fastslow.bench.sac import ACT, OBS, _batch, _PlainSAC
from fastslow.perf import tune_malloc
from fastslow.sac import SACModules, SACUpdate, make_sac

LOW, HIGH = -torch.ones(ACT), torch.ones(ACT)


def _sac(*, vmap: bool = True) -> SACModules:
    sac = make_sac(OBS, LOW, HIGH)
    sac.loss.deactivate_vmap = not vmap
    return sac


def _loss_total(sac: SACModules, batch) -> torch.Tensor:
    out = sac.loss(batch)
    return out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]


class OneOptimizer:
    """One fused Adam over the actor, critic and alpha parameter groups."""

    def __init__(self, sac: SACModules) -> None:
        loss = sac.loss
        groups = [
            {"params": list(loss.actor_network_params.values(True, True))},
            {"params": list(loss.qvalue_network_params.values(True, True))},
            {"params": [loss.log_alpha]},
        ]
        self.sac, self.opt = sac, torch.optim.Adam(groups, lr=3e-4, fused=True)

    def __call__(self, batch) -> None:
        total = _loss_total(self.sac, batch)
        self.opt.zero_grad(set_to_none=True)
        total.backward()
        self.opt.step()
        self.sac.target_update.step()


class CompiledUpdate:
    """``torch.compile`` of loss, backward, capturable Adam steps and target update."""

    def __init__(self, sac: SACModules) -> None:
        loss, kw = sac.loss, {"lr": torch.tensor(3e-4), "capturable": True}
        self.sac = sac
        self.opts = [
            torch.optim.Adam(list(loss.actor_network_params.values(True, True)), **kw),
            torch.optim.Adam(list(loss.qvalue_network_params.values(True, True)), **kw),
            torch.optim.Adam([loss.log_alpha], **kw),
        ]
        self.step = torch.compile(self._step)

    def _step(self, batch) -> None:
        total = _loss_total(self.sac, batch)
        for opt in self.opts:
            opt.zero_grad(set_to_none=True)
        total.backward()
        for opt in self.opts:
            opt.step()
        self.sac.target_update.step()

    def __call__(self, batch) -> None:
        self.step(batch)


class Bf16Update(SACUpdate):
    """Our update under ``torch.autocast("cpu", dtype=torch.bfloat16)``."""

    def __call__(self, batch) -> dict[str, float]:
        with torch.autocast("cpu", dtype=torch.bfloat16):
            return super().__call__(batch)


REFERENCE = "TorchRL reference (SACLoss + 3 Adam, eager)"
VARIANTS: dict[str, Callable[[], Callable]] = {
    REFERENCE: lambda: SACUpdate(_sac(), fused=False),
    "ours (SACUpdate, fused Adam)": lambda: SACUpdate(_sac(), fused=True),
    "+ deactivate_vmap": lambda: SACUpdate(_sac(vmap=False), fused=True),
    "+ one fused Adam": lambda: OneOptimizer(_sac(vmap=False)),
    "torch.compile of the loss": lambda: SACUpdate(_sac(), fused=True, compile=True),
    "torch.compile of the whole update": lambda: CompiledUpdate(_sac()),
    "bfloat16 autocast": lambda: Bf16Update(_sac(), fused=True),
    "plain PyTorch": _PlainSAC,
}


def main(threads: int) -> None:
    """Time every variant and print the table."""
    torch.set_num_threads(threads)
    tune_malloc()
    torch.manual_seed(0)
    batch = _batch()
    updates = {}
    for name, make in VARIANTS.items():
        start = time.perf_counter()
        update = make()
        for _ in range(3):  # warm-up, and the compiles
            update(batch)
        updates[name] = update
        print(f"{name}: built and warmed up in {time.perf_counter() - start:.1f} s", flush=True)
    rates: dict[str, list[float]] = {k: [] for k in updates}
    for _ in range(6):
        for name, update in updates.items():
            for _ in range(5):
                update(batch)
            start = time.perf_counter()
            for _ in range(60):
                update(batch)
            rates[name].append(60 / (time.perf_counter() - start))
    ref = statistics.median(rates[REFERENCE])
    print(f"\n{threads} thread(s), torch {torch.__version__}\n")
    print("| update | updates/s | vs reference | range |\n| --- | --- | --- | --- |")
    for name, r in rates.items():
        med = statistics.median(r)
        print(f"| {name} | {med:.0f} | {med / ref:.2f} | {min(r):.0f}–{max(r):.0f} |")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else torch.get_num_threads())
