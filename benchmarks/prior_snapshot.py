"""The SAC prior's rollout on an elite snapshot against gathering the elites at every step.

    python benchmarks/prior_snapshot.py [--rounds 4] [--threads 1]

Builds ``recipes/paper/fig7_combined_cpu.yaml``'s agent on seed 0's kept pretraining
(``docs/results/pretrained/fig5_sac_cpu-s0.pt``) and takes its evaluation planner (the
SAC-adjusted iCEM, horizon 15, on the 7-member ensemble's 5 elites). ``PolicyPrior``
rolls the SAC actor through the model's mean; before, each of its 15 steps called
``GaussianEnsemble.predict(mode="mean")``, which gathers the elites' weights for every
layer (``weight[elite_idx]``) on every call; now it rolls out on
``GaussianEnsemble.subset(elite_idx)``, rebuilt only when the model changes. This script
times both in one process, alternating, per round: the prior alone and one whole plan,
for 1 and 3 envs (the median of 20 calls each), and checks that both give bitwise the
same prior sequences.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import torch
from planner_batch_profile import fig7_agent  # benchmarks/, beside this script
from torch import Tensor

from fastslow.planners import PolicyPrior
from fastslow.types import ActionFn


@torch.no_grad()
def gathering_roll(self: PolicyPrior, obs: Tensor, policy: ActionFn) -> Tensor:
    """The rollout as it was: ``predict(mode="mean")`` on the ensemble at every step."""
    actions = []
    for _ in range(self.horizon):
        a = policy(obs)
        actions.append(a)
        obs, _ = self.model.predict(obs, a, mode="mean")
    return torch.stack(actions, 1)


def median_ms(fn: Callable[[], object], n: int = 20) -> float:
    """Median wall time of ``n`` calls, in ms (after one warm-up call)."""
    fn()
    times = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1000 * statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=4)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    agent = fig7_agent(args.threads)
    planner = agent.eval_planner
    prior = planner.prior
    if not isinstance(prior, PolicyPrior):
        raise SystemExit(f"the evaluation planner's prior is {type(prior).__name__}")
    obs = agent.held_out_real()["observation"][:3].float()
    snapshot_roll = PolicyPrior._roll
    rolls = {"gathering": gathering_roll, "snapshot": snapshot_roll}
    for envs in (1, 3):
        a, b = (
            gathering_roll(prior, obs[:envs], prior.act),
            snapshot_roll(prior, obs[:envs], prior.act),
        )
        print(f"{envs} env(s): prior sequences bitwise equal: {torch.equal(a, b)}")
    print(f"# {args.threads} thread(s), {args.rounds} rounds, median of 20 calls, ms")
    print(
        "| round | envs | prior, gathering | prior, snapshot | plan, gathering | plan, snapshot |"
    )
    print("| --- | --- | --- | --- | --- | --- |")
    ratios: dict[tuple[int, str], list[float]] = {}
    for r in range(args.rounds):
        for envs in (1, 3):
            o = obs[:envs]
            again = torch.zeros(envs, dtype=torch.bool)
            row = {}
            order = list(rolls.items()) if r % 2 == 0 else list(rolls.items())[::-1]
            for name, roll in order:
                PolicyPrior._roll = roll  # type: ignore[method-assign]
                row["prior", name] = median_ms(lambda o=o: prior(o))
                planner.reset()
                planner.plan(o, torch.ones(envs, dtype=torch.bool))
                row["plan", name] = median_ms(lambda o=o, again=again: planner.plan(o, again))
            PolicyPrior._roll = snapshot_roll  # type: ignore[method-assign]
            for what in ("prior", "plan"):
                ratios.setdefault((envs, what), []).append(
                    row[what, "gathering"] / row[what, "snapshot"]
                )
            print(
                f"| {r + 1} | {envs} | {row['prior', 'gathering']:.2f} | "
                f"{row['prior', 'snapshot']:.2f} | {row['plan', 'gathering']:.1f} | "
                f"{row['plan', 'snapshot']:.1f} |"
            )
    for (envs, what), rs in sorted(ratios.items()):
        print(
            f"{envs} env(s), {what}: gathering / snapshot median {statistics.median(rs):.2f} "
            f"[{min(rs):.2f}, {max(rs):.2f}]"
        )


if __name__ == "__main__":
    main()
