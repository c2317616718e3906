"""What bounds one SAC update on this CPU: its GEMM share, the GEMM rate, compile.

    python benchmarks/sac_bound.py [THREADS] > benchmarks/results/sac-bound-<cpu>.txt

Prints, for the update the agents run (``SACUpdate`` on ``FastSACLoss``, HalfCheetah
sizes, two hidden layers of 256, batch 256, fused Adam, ``tune_malloc`` applied as the
``fastslow`` command does):

- milliseconds per update (median of 5 rounds of 200);
- the share of its profiled CPU time in GEMM kernels (``mm``, ``addmm``, ``bmm``,
  ``baddbmm``) and the largest other kernels (``torch.profiler``, 100 updates);
- the float32 GEMM rate at the update's shapes (256 x 256 weights, 256 to 1024 rows),
  and the bfloat16 one at 256 rows (what bf16 autocast would run on);
- the same update with ``compile=True`` (``torch.compile`` of the loss): its compile
  time and milliseconds per update.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

import torch

from fastslow.bench.sac import _batch  # the bench's HalfCheetah-sized batch
from fastslow.perf import tune_malloc
from fastslow.sac import SACUpdate, make_sac

OBS, ACT, H = 17, 6, 256
GEMMS = ("aten::mm", "aten::addmm", "aten::bmm", "aten::baddbmm")


def _median_ms(step, n: int = 200, rounds: int = 5) -> float:
    for _ in range(20):
        step()
    times = []
    for _ in range(rounds):
        start = time.perf_counter()
        for _ in range(n):
            step()
        times.append((time.perf_counter() - start) / n * 1e3)
    return statistics.median(times)


def _commit() -> str:
    root = Path(__file__).resolve().parent.parent
    out = subprocess.run(
        ["git", "-C", str(root), "rev-parse", "--short", "HEAD"], capture_output=True, text=True
    )
    dirty = subprocess.run(
        ["git", "-C", str(root), "status", "--porcelain", "fastslow"],
        capture_output=True,
        text=True,
    ).stdout.strip()
    return out.stdout.strip() + (" (uncommitted changes under fastslow/)" if dirty else "")


def header(command: str, threads: int) -> None:
    """Print a report's two header lines: the command, then date, CPU, threads, torch, commit."""
    cpu = next(
        (
            line.split(":", 1)[1].strip()
            for line in Path("/proc/cpuinfo").read_text().splitlines()
            if line.startswith("model name")
        ),
        "unknown",
    )
    print(f"# python {command}")
    print(
        f"# {datetime.now(UTC):%Y-%m-%d %H:%M} UTC, {cpu}, {threads} thread(s), "
        f"torch {torch.__version__}, commit {_commit()}"
    )


def main(threads: int) -> None:
    torch.set_num_threads(threads)
    tune_malloc()
    header(f"benchmarks/sac_bound.py {threads}", threads)
    torch.manual_seed(0)
    batch = _batch()
    low, high = -torch.ones(ACT), torch.ones(ACT)
    update = SACUpdate(make_sac(OBS, low, high, hidden_size=H))
    eager_ms = _median_ms(lambda: update(batch, metrics=False))
    print(f"update (eager): {eager_ms:.2f} ms")

    from torch.profiler import ProfilerActivity, profile

    n = 100
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(n):
            update(batch, metrics=False)
    events = prof.key_averages()
    total = sum(e.self_cpu_time_total for e in events)
    gemm = sum(e.self_cpu_time_total for e in events if e.key in GEMMS)
    print(
        f"profiled: {total / n / 1e3:.2f} ms per update, GEMMs {gemm / total:.0%} "
        f"({gemm / n / 1e3:.2f} ms)"
    )
    for e in sorted(events, key=lambda e: -e.self_cpu_time_total)[:8]:
        print(
            f"  {e.key:36s} {e.self_cpu_time_total / total:6.1%}  "
            f"{e.count / n:5.1f} calls per update"
        )

    for rows in (256, 512, 1024):
        a, w, bias = torch.randn(rows, H), torch.randn(H, H), torch.randn(H)
        ms = _median_ms(lambda a=a, w=w, bias=bias: torch.addmm(bias, a, w.t()), n=300)
        print(f"GEMM {rows} x {H} x {H}: {2 * rows * H * H / (ms * 1e-3) / 1e9:.0f} GFLOP/s")

    a, w = torch.randn(256, H).bfloat16(), torch.randn(H, H).bfloat16()
    ms = _median_ms(lambda: a @ w, n=20, rounds=3)
    print(f"GEMM 256 x {H} x {H} in bfloat16: {2 * 256 * H * H / (ms * 1e-3) / 1e9:.1f} GFLOP/s")

    compiled = SACUpdate(make_sac(OBS, low, high, hidden_size=H), compile=True)
    start = time.perf_counter()
    for _ in range(3):
        compiled(batch, metrics=False)
    compile_s = time.perf_counter() - start
    compiled_ms = _median_ms(lambda: compiled(batch, metrics=False))
    print(
        f"update (compile=True): {compiled_ms:.2f} ms after {compile_s:.1f} s for the "
        f"first 3 updates (eager {eager_ms:.2f} ms)"
    )


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 1)
