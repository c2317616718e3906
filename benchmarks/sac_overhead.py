"""What the SAC hot path pays outside arithmetic, and what the plain-tensor calls save.

    python benchmarks/sac_overhead.py [THREADS] > benchmarks/results/sac-overhead-<cpu>.txt

Everything in one process, interleaved round by round (this machine is shared and
noisy), CPU time per call (``time.process_time``), medians over the rounds:

- the actor's ``(loc, scale)`` through its modules (``nn.Sequential`` → TorchRL ``MLP``
  → ``Linear``/``ReLU``, ``NormalParamExtractor``) against :class:`PlainActor` on the
  same weights, at 1 row (acting), 8 rows × 8 units (fixed cost) and 256 × 256 (the
  update's batch);
- the three Adam steps of a SAC update (``step()`` each) against the one fused call of
  :meth:`SACUpdate._step`;
- the whole update (HalfCheetah sizes, 256 × 256, batch 256) with both off — what it
  was before — against both on, and at 8 rows × 8 units, where nearly all of it is
  fixed cost.

Each pair's results are bitwise equal (``tests/test_sac_plain.py``); this measures only
their time.
"""

from __future__ import annotations

import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import torch

from fastslow.perf import tune_malloc
from fastslow.sac import SACUpdate, make_sac
from fastslow.sac.plain import PlainActor
from fastslow.sac.replay import Transitions

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sac_bound import header

OBS, ACT = 17, 6


def _transitions(rows: int) -> Transitions:
    g = torch.Generator().manual_seed(1)
    return Transitions(
        torch.randn(rows, OBS, generator=g),
        torch.rand(rows, ACT, generator=g) * 2 - 1,
        torch.randn(rows, OBS, generator=g),
        torch.randn(rows, 1, generator=g),
        torch.zeros(rows, 1, dtype=torch.bool),
        torch.zeros(rows, 1, dtype=torch.bool),
    )


def _pair(
    before: Callable[[], object], after: Callable[[], object], n: int, rounds: int = 15
) -> tuple[float, float, float]:
    """Median µs per call of each (CPU time), and the median of the per-round ratios."""
    for f in (before, after):
        for _ in range(max(3, n // 10)):
            f()
    times: dict[str, list[float]] = {"before": [], "after": []}
    for r in range(rounds):
        order = (("before", before), ("after", after))
        for name, f in order if r % 2 == 0 else order[::-1]:
            start = time.process_time()
            for _ in range(n):
                f()
            times[name].append((time.process_time() - start) / n * 1e6)
    ratios = [b / a for b, a in zip(times["before"], times["after"], strict=True)]
    return (
        statistics.median(times["before"]),
        statistics.median(times["after"]),
        statistics.median(ratios),
    )


def _update(hidden: int, *, plain: bool) -> SACUpdate:
    torch.manual_seed(0)
    update = SACUpdate(make_sac(OBS, -torch.ones(ACT), torch.ones(ACT), hidden_size=hidden))
    if not plain:  # what the update ran before: module calls and three Adam steps
        update.sac.loss._actor_fn.plain = False
        update._fused = False
    return update


def main(threads: int) -> None:
    torch.set_num_threads(threads)
    tune_malloc()
    header(f"benchmarks/sac_overhead.py {threads}", threads)
    print("# CPU µs per call, median of 15 interleaved rounds; ratio = before / after")
    print(f"{'what':52s} {'before':>9s} {'after':>9s} {'ratio':>6s}")

    def row(what: str, result: tuple[float, float, float]) -> None:
        before, after, ratio = result
        print(f"{what:52s} {before:9.1f} {after:9.1f} {ratio:6.2f}")

    for rows, hidden, n in ((1, 256, 2000), (8, 8, 2000), (256, 256, 200)):
        sac = make_sac(OBS, -torch.ones(ACT), torch.ones(ACT), hidden_size=hidden)
        net = sac.actor.module[0].module
        plain = PlainActor(net)
        obs = torch.randn(rows, OBS)
        with torch.no_grad():
            row(
                f"actor (loc, scale), {rows} row(s), {hidden} units, no grad",
                _pair(lambda net=net, obs=obs: net(obs), lambda p=plain, obs=obs: p(obs), n),
            )

    for hidden, rows, n in ((256, 256, 50), (8, 8, 1000)):
        before, after = _update(hidden, plain=False), _update(hidden, plain=True)
        batch = _transitions(rows)
        for u in (before, after):
            u(batch, metrics=False)  # creates the optimizers' state
        row(
            f"Adam steps of one update, {hidden} units (3 vs 1 call)",
            _pair(lambda u=before: [opt.step() for opt in u._opts], after._step, n * 4),
        )
        row(
            f"SAC update, {hidden} units, batch {rows}",
            _pair(
                lambda u=before, b=batch: u(b, metrics=False),
                lambda u=after, b=batch: u(b, metrics=False),
                n,
            ),
        )


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 1)
