"""How fast this CPU multiplies matrices of the planner's shapes: the bound on FLOP shares.

    python benchmarks/gemm_ceiling.py [THREADS]

The FLOP-share goals (model FLOP rate during planning ≥ 80 % of the float32 matmul rate)
measure against a large square GEMM. This script times, in float32 and bfloat16, that
GEMM, the batched GEMMs one planning step of the 7 x 4x200 ensemble and of the paper's
1 x 2x200 model is made of (400 candidates per member), SiLU on a hidden activation, and
the whole folded-model step: what a step could reach with no overhead at all.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable

import torch
import torch.nn.functional as F

from fastslow.models import FoldedMeanModel, GaussianEnsemble
from fastslow.perf import tune_malloc

OBS, ACT, ROWS, WIDTH = 17, 6, 400, 200


def best_seconds(fn: Callable[[], object], n: int = 20) -> float:
    """Best of 7 timings of ``n`` calls, per call, after a warm-up."""
    for _ in range(3):
        fn()
    times = []
    for _ in range(7):
        start = time.perf_counter()
        for _ in range(n):
            fn()
        times.append((time.perf_counter() - start) / n)
    return min(times)


def gemm_rate(batch: int, m: int, k: int, n: int, dtype: torch.dtype) -> float:
    """GFLOP/s of ``baddbmm`` on ``[batch, m, k] x [batch, k, n]``."""
    x, w = torch.randn(batch, m, k, dtype=dtype), torch.randn(batch, k, n, dtype=dtype)
    bias = torch.randn(batch, 1, n, dtype=dtype)
    return 2 * batch * m * k * n / best_seconds(lambda: torch.baddbmm(bias, x, w)) / 1e9


def main(threads: int) -> None:
    """Print the table."""
    torch.set_num_threads(threads)
    tune_malloc()
    torch.manual_seed(0)
    print(f"{threads} thread(s), torch {torch.__version__}\n")
    print("| what | float32 | bfloat16 |\n| --- | --- | --- |")
    square = {}
    for dt in (torch.float32, torch.bfloat16):
        a, b = torch.randn(4096, 4096, dtype=dt), torch.randn(4096, 4096, dtype=dt)
        square[dt] = 2 * 4096**3 / best_seconds(lambda a=a, b=b: a @ b, n=3) / 1e9
    print(
        f"| GEMM 4096² (the ceiling) | {square[torch.float32]:.0f} GFLOP/s | "
        f"{square[torch.bfloat16]:.0f} GFLOP/s |"
    )
    shapes = {
        "ensemble hidden layer, 7 x [400x200]·[200x200]": (7, ROWS, WIDTH, WIDTH),
        "ensemble first layer, 7 x [400x23]·[23x200]": (7, ROWS, OBS + ACT, WIDTH),
        "ensemble head (means), 7 x [400x200]·[200x18]": (7, ROWS, WIDTH, OBS + 1),
        "paper-model hidden layer, [400x200]·[200x200]": (1, ROWS, WIDTH, WIDTH),
    }
    for name, shape in shapes.items():
        r32, r16 = (gemm_rate(*shape, dt) for dt in (torch.float32, torch.bfloat16))
        print(
            f"| {name} | {r32:.0f} GFLOP/s ({r32 / square[torch.float32]:.0%}) | "
            f"{r16:.0f} GFLOP/s ({r16 / square[torch.bfloat16]:.0%}) |"
        )
    for dt in (torch.float32, torch.bfloat16):
        x = torch.randn(7, ROWS, WIDTH).to(dt)  # out of place: repeated in-place SiLU
        us = 1e6 * best_seconds(lambda x=x: F.silu(x), n=50)  # would reach denormals
        print(f"| SiLU on [7, 400, 200], {dt} | {us:.0f} µs | |")
    for members, layers in ((7, 4), (1, 2)):
        model = GaussianEnsemble(OBS, ACT, members=members, elites=members, hidden_layers=layers)
        obs = torch.randn(members, ROWS, OBS)
        act = torch.rand(members, ROWS, ACT) * 2 - 1
        flop = (
            2 * members * ROWS * ((OBS + ACT) * WIDTH + (layers - 1) * WIDTH**2 + WIDTH * (OBS + 1))
        )
        row = []
        for dt in (torch.float32, torch.bfloat16):
            folded = FoldedMeanModel(model, dt)
            s = best_seconds(lambda f=folded, o=obs, a=act: f.step_members(o, a, None), n=50)
            rate = flop / s / 1e9
            row.append(f"{1e3 * s:.2f} ms, {rate:.0f} GFLOP/s ({rate / square[dt]:.0%})")
        print(f"| whole folded step, {members} x {layers}x200 | {row[0]} | {row[1]} |")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else torch.get_num_threads())
