"""Time one batched plan of the Fig. 7 evaluation planner for 1, 3 and 5 envs, and profile it.

    python benchmarks/planner_batch_profile.py [ENVS_TO_PROFILE] [--threads N]

Builds ``recipes/paper/fig7_combined_cpu.yaml``'s agent on seed 0's kept pretraining
(``docs/results/pretrained/fig5_sac_cpu-s0.pt``), takes its evaluation planner (the
SAC-adjusted iCEM that plays the slow phase's evaluation episodes as one batched env)
and plans from the first held-out states of ``D_real``: one warm-up plan, then the mean
of 20 plans per batch size, one torch thread (``--threads N``: N). With an argument, it
also prints the torch profiler's table for that batch size (10 plans). It measures how
far batching the evaluation episodes can go (the architecture issue's
``planner/eval_batched`` goal): the batched plan costs more than one env's as its GEMMs
grow, so the ratio ``E * t(1) / t(E)`` bounds what batching saves on planning.
"""

from __future__ import annotations

import sys
import time

import torch

from fastslow.agents.fast_slow import FastSlowAgent
from fastslow.config import load_config
from fastslow.experiments.build import build_agent
from fastslow.experiments.loop import RealEnvs
from fastslow.experiments.pretrained import init_parts, load_pretrained


def fig7_agent(threads: int) -> FastSlowAgent:
    """Fig. 7's combined agent on seed 0's kept pretraining, torch at ``threads`` threads."""
    torch.set_num_threads(threads)
    cfg = load_config(
        "recipes/paper/fig7_combined_cpu.yaml", ["run.seed=0", f"run.threads={threads}"]
    )
    agent = build_agent(cfg, RealEnvs.make(cfg))
    if not isinstance(agent, FastSlowAgent):
        raise SystemExit(f"fig7_combined_cpu.yaml built a {type(agent).__name__}")
    parts = {k: v for k, v in agent.parts().items() if k not in ("envs", "log")}
    init_parts(parts, load_pretrained(cfg.run.init_from, 0))
    return agent


def main(argv: list[str]) -> None:
    threads = 1
    if "--threads" in argv:
        i = argv.index("--threads")
        if i + 1 >= len(argv) or not argv[i + 1].isdigit():
            raise SystemExit("--threads takes a number of threads")
        threads = int(argv[i + 1])
        argv = argv[:i] + argv[i + 2 :]
    agent = fig7_agent(threads)
    planner = agent.eval_planner
    obs = agent.held_out_real()["observation"][:5].float()

    def seconds(envs: int, n: int = 20) -> float:
        planner.reset()
        o = obs[:envs]
        planner.plan(o, torch.ones(envs, dtype=torch.bool))
        again = torch.zeros(envs, dtype=torch.bool)
        t = time.perf_counter()
        for _ in range(n):
            planner.plan(o, again)
        return (time.perf_counter() - t) / n

    one = seconds(1)
    print(f"1 env: {1000 * one:.1f} ms per plan")
    for envs in (3, 5):
        t = seconds(envs)
        print(f"{envs} envs: {1000 * t:.1f} ms per batched plan; {envs} x one / batched = "
              f"{envs * one / t:.2f}")  # fmt: skip
    if argv:
        from torch.profiler import ProfilerActivity, profile

        with profile(activities=[ProfilerActivity.CPU]) as prof:
            seconds(int(argv[0]), 10)
        print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=12))


if __name__ == "__main__":
    main(sys.argv[1:])
