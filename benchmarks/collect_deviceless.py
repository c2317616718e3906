"""A device-less CPU env against one tagged ``cpu``: the same batches, collected faster.

    python benchmarks/collect_deviceless.py [ROUNDS] \\
        > benchmarks/results/collect-deviceless-<cpu>.txt

``make_env`` builds TorchRL's ``GymEnv`` with ``device=None`` on the CPU; before
2026-12-23 it passed ``device="cpu"``, with which ``GymLikeEnv._step`` runs a
``TensorDict.to("cpu")`` on every step with nothing to move. This collects 2,250 steps
(after one warm-up batch) with a TorchRL ``Collector`` on ``make_env`` driving
``FastActor`` (256 × 256, seed 0), both ways, interleaved ``ROUNDS`` times (default 3)
in one process at one thread, and prints ms per step and whether every collected entry
is bitwise equal between the two.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import torch
from torchrl.collectors import Collector

import fastslow.envs.make as make_mod
from fastslow.config import EnvConfig
from fastslow.envs import make_env
from fastslow.sac import make_sac

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sac_bound import header

STEPS, BATCH = 2250, 250


def _collect(tagged: bool) -> tuple[float, object]:
    real = make_mod.GymEnv
    if tagged:  # what make_env built before: GymEnv(device="cpu")
        make_mod.GymEnv = lambda name, device=None: real(name, device="cpu")  # type: ignore[misc]
    try:
        env = make_env(EnvConfig(), seed=0)
    finally:
        make_mod.GymEnv = real  # type: ignore[misc]
    torch.manual_seed(0)
    sac = make_sac(17, -torch.ones(6), torch.ones(6))
    collector = Collector(env, sac.fast_actor, frames_per_batch=BATCH, total_frames=STEPS + BATCH)
    batches = iter(collector)
    next(batches)
    start = time.perf_counter()
    data = torch.cat(list(batches))
    ms = (time.perf_counter() - start) / STEPS * 1e3
    collector.shutdown()
    return ms, data


def main(rounds: int) -> None:
    torch.set_num_threads(1)
    header(f"benchmarks/collect_deviceless.py {rounds}", 1)
    times: dict[str, list[float]] = {"device='cpu'": [], "device=None": []}
    same = True
    for r in range(rounds):
        order = [("device='cpu'", True), ("device=None", False)]
        results = {}
        for name, tagged in order if r % 2 == 0 else order[::-1]:
            ms, results[name] = _collect(tagged)
            times[name].append(ms)
        a, b = results.values()
        same &= all(torch.equal(a.get(k), b.get(k)) for k in a.keys(True, True))
        same &= set(a.keys(True, True)) == set(b.keys(True, True))
    for name, ms in times.items():
        each = ", ".join(f"{m:.3f}" for m in ms)
        print(f"GymEnv({name}): {each} ms per step; median {statistics.median(ms):.3f}")
    ratios = [a / b for a, b in zip(*times.values(), strict=True)]
    print(f"per-round ratio tagged / device-less: {', '.join(f'{x:.2f}' for x in ratios)}")
    print(f"every collected entry bitwise equal in every round: {same}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 3)
