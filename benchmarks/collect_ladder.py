"""Where fast-mode collection's time goes, unprofiled: one layer added at a time.

    python benchmarks/collect_ladder.py [ROUNDS] [STEPS]

``collect/fast_mode`` (``fastslow bench --only collect``) compares the whole fast-mode
pipeline with a raw gymnasium loop. A profiler splits that pipeline's time, but it adds
its own cost to every Python call, most to the smallest, so it misstates the share of
the many small TensorDict operations a key adds. This script measures instead: the same
actor (the SAC actor of a fresh agent, 256x256, ``FastActor``), HalfCheetah-v5 with
250-step episodes, one thread, and at each rung one more layer than at the rung before:

- ``raw``: the hand-written gymnasium loop of ``collect/fast_mode``;
- ``GymEnv.rollout``: TorchRL's ``GymEnv`` (device-less, as ``make_env`` builds it),
  random actions, no transforms, no collector;
- ``Collector + DoubleToFloat``: a TorchRL ``Collector`` driving the actor on
  ``GymEnv`` with the one transform the actor needs (float32 observations), built as
  ``RealEnvs.collector`` builds it (``track_traj_ids=False``; so are the rungs after it);
  its episodes end at gymnasium's own 1,000-step limit, those of the later rungs at
  ``StepCounter``'s 250; the collector rungs leave their first batch (which builds the
  collector's buffers) out of the time;
- ``+ StepCounter``, ``+ RewardSum``, ``+ InitTracker``: TorchRL's transforms of
  ``make_env``, in its order;
- ``+ DynamicsShift``: ours, the last transform of ``make_env`` (the ``dynamics`` keys);
- ``+ OracleDetector``: ours (``change``, ``change_score``);
- ``the same, track_traj_ids=True``: that stack with the ``Collector``'s default, which
  copies and updates ``("collector", "traj_ids")`` on every step (before 2026-12-24,
  ours);
- ``pipeline``: ``collect/fast_mode``'s own side (``FastSlowPolicy``, every batch into
  ``D_real``, one metrics line per episode), timed as that entry times it (its first
  batch included).

The rungs run in turn, ``ROUNDS`` times (default 3; every other round in reverse order),
``STEPS`` steps each (default 3,000); it prints each round, then per rung the median
steps/s, the median of its per-round ratio to that round's ``raw``, and what the layer
adds per step (µs) over the rung it is added to (:data:`BASE`): the median over rounds
of the two rungs' difference within a round, with the smallest and largest. The
pipeline rung has no such column (timed with its first batch, the collector rungs
without).
"""

from __future__ import annotations

import dataclasses
import statistics
import sys
import time
from collections.abc import Callable

import torch
from torchrl.collectors import Collector
from torchrl.envs import (
    Compose,
    DoubleToFloat,
    GymEnv,
    InitTracker,
    RewardSum,
    StepCounter,
    Transform,
    TransformedEnv,
)

from fastslow.bench import collect as bench_collect
from fastslow.config import Config, EnvConfig
from fastslow.envs.make import dynamics_shift
from fastslow.experiments.build import make_learner
from fastslow.experiments.loop import RealEnvs
from fastslow.sac import FastActor
from fastslow.switching import OracleDetector

EPISODE = 250


def config(steps: int) -> Config:
    """The config ``collect/fast_mode`` measures with (HalfCheetah-v5, 250-step episodes)."""
    cfg = Config(env=EnvConfig(name="HalfCheetah-v5", max_episode_steps=EPISODE))
    return dataclasses.replace(
        cfg,
        agent=dataclasses.replace(cfg.agent, total_steps=steps, buffer_size=steps),
        logging=dataclasses.replace(cfg.logging, progress=False),
    )


def floor(steps: int) -> float:
    """``GymEnv.rollout`` alone, random actions, device-less: steps/s."""
    env = GymEnv("HalfCheetah-v5", device=None, max_episode_steps=EPISODE)
    env.set_seed(0)
    env.rollout(EPISODE, break_when_any_done=False)
    start = time.perf_counter()
    env.rollout(steps, break_when_any_done=False)
    return steps / (time.perf_counter() - start)


def collected(
    actor: FastActor, transforms: list[Transform], steps: int, track_traj_ids: bool = False
) -> float:
    """A ``Collector`` driving ``actor`` on ``GymEnv`` + ``transforms``: steps/s."""
    env = TransformedEnv(GymEnv("HalfCheetah-v5", device=None), Compose(*transforms))
    env.set_seed(0)
    collector = Collector(
        env,
        actor,
        frames_per_batch=EPISODE,
        total_frames=steps + EPISODE,
        track_traj_ids=track_traj_ids,
    )
    batches = iter(collector)
    next(batches)  # warm-up: the first batch builds the collector's buffers
    start = time.perf_counter()
    for _ in batches:
        pass
    rate = steps / (time.perf_counter() - start)
    collector.shutdown()
    return rate


def rungs(cfg: Config, actor: FastActor, steps: int) -> dict[str, Callable[[], float]]:
    """Each rung's measurement, in order."""

    def stack(k: int, oracle: bool = False, track: bool = False) -> Callable[[], float]:
        def run() -> float:
            ts: list[Transform] = [
                StepCounter(max_steps=EPISODE),
                DoubleToFloat(),
                RewardSum(),
                InitTracker(),
                dynamics_shift(cfg.env),
            ][:k]
            if k == 0:
                ts = [DoubleToFloat()]
            if oracle:
                ts.append(OracleDetector())
            return collected(actor, ts, steps, track_traj_ids=track)

        return run

    return {
        "raw": lambda: bench_collect._raw(actor, steps, EPISODE),
        "GymEnv.rollout": lambda: floor(steps),
        "Collector + DoubleToFloat": stack(0),
        "+ StepCounter": stack(2),
        "+ RewardSum": stack(3),
        "+ InitTracker": stack(4),
        "+ DynamicsShift (ours)": stack(5),
        "+ OracleDetector (ours)": stack(5, oracle=True),
        "the same, track_traj_ids=True": stack(5, oracle=True, track=True),
        "pipeline (ours)": lambda: bench_collect._ours(cfg, steps)[0],
    }


#: The rung each rung's "added" column is measured over (none: not a layer of the stack
#: above it; the pipeline is timed with its first batch, the collector rungs without).
BASE = {
    "Collector + DoubleToFloat": "raw",
    "+ StepCounter": "Collector + DoubleToFloat",
    "+ RewardSum": "+ StepCounter",
    "+ InitTracker": "+ RewardSum",
    "+ DynamicsShift (ours)": "+ InitTracker",
    "+ OracleDetector (ours)": "+ DynamicsShift (ours)",
    "the same, track_traj_ids=True": "+ OracleDetector (ours)",
}


def main() -> None:
    rounds = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    steps = int(sys.argv[2]) if len(sys.argv) > 2 else 3_000
    torch.set_num_threads(1)
    cfg = config(steps)
    envs = RealEnvs.make(cfg)
    actor = make_learner(cfg, envs, model_based=True).sac.fast_actor
    measure = rungs(cfg, actor, steps)
    rates: dict[str, list[float]] = {name: [] for name in measure}
    for r in range(rounds):
        # every other round in reverse, so that a drift within a round is not charged to
        # the later rungs alone
        order = list(measure) if r % 2 == 0 else list(reversed(measure))
        for name in order:
            rates[name].append(measure[name]())
        line = [f"{n} {rates[n][-1]:,.0f} ({rates[n][-1] / rates['raw'][-1]:.2f})" for n in measure]
        print(f"round {r + 1} ({'forward' if r % 2 == 0 else 'reverse'}): " + "; ".join(line))
    us = {n: [1e6 / v for v in vs] for n, vs in rates.items()}
    print(
        f"\nover {rounds} rounds, {steps:,} steps per rung: the median steps/s; of raw, the "
        "median of each round's rate over that round's raw loop; µs per step, the median; "
        "added, the median over rounds of the rung's µs per step minus its base rung's in "
        "the same round [smallest, largest]"
    )
    print("| rung | steps/s | of raw | µs per step | added over | added, µs |")
    print("| --- | --- | --- | --- | --- | --- |")
    for name in measure:
        share = statistics.median(a / b for a, b in zip(rates[name], rates["raw"], strict=True))
        base = BASE.get(name)
        added = "—"
        if base is not None:
            d = [a - b for a, b in zip(us[name], us[base], strict=True)]
            added = f"{statistics.median(d):+.0f} [{min(d):+.0f}, {max(d):+.0f}]"
        print(
            f"| {name} | {statistics.median(rates[name]):,.0f} | {share:.2f} | "
            f"{statistics.median(us[name]):.0f} | {base or '—'} | {added} |"
        )


if __name__ == "__main__":
    main()
