"""Planner benchmarks: ours vs TorchRL's ``CEMPlanner`` on the same model, same run.

- ``planner/cem_fp32_paper_model``, ``planner/cem_fp32_ensemble``: plain CEM at equal
  work (population 400, horizon 30, 5 iterations, top-k 64; the same candidates through
  the same networks), ms per action; plus the model FLOP rate during our planning as a
  share of the float32 matmul rate; ``…_compiled``: the same with ``planner.compile``
  (the compile itself not counted).
- ``planner/icem_evals``: model evaluations iCEM needs to reach the planned return that
  plain CEM reaches at population 400.
- ``planner/bf16``: our planning with bfloat16 network passes vs float32.
- ``planner/equal_quality``: ms per action of our best configuration vs TorchRL for a
  plan of (at least) the same planned return.

The model is trained briefly on random HalfCheetah transitions so that the planning
problem has the structure of the real one. TorchRL's planner does not return its action
sequence; it runs the same algorithm as our plain CEM with momentum 0, init std 1 and
no warm start, so that configuration's planned return stands for TorchRL's quality.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict
from torchrl.modules.planners import CEMPlanner

from fastslow import keys
from fastslow.bench.common import Result, matmul_gflops, seconds
from fastslow.models import EnsembleTrainer, GaussianEnsemble, ModelEnv
from fastslow.planners import CEMOptimizer, ModelReturn

__all__ = ["run"]

OBS, ACT = 17, 6
H, POP, ITERS, TOPK = 30, 400, 5, 64


def _data(steps: int, seed: int = 0) -> TensorDict:
    import gymnasium as gym
    import numpy as np

    env = gym.make("HalfCheetah-v5")
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    rows = []
    for t in range(steps):
        act = rng.uniform(-1, 1, size=ACT)
        nxt, r, _, _, _ = env.step(act)
        rows.append((obs, act, nxt, [r]))
        obs = nxt if (t + 1) % 250 else env.reset()[0]
    o, a, n, r = (torch.tensor(np.array(x), dtype=torch.float32) for x in zip(*rows, strict=True))
    return TensorDict(
        {keys.OBSERVATION: o, keys.ACTION: a, keys.NEXT: {keys.OBSERVATION: n, keys.REWARD: r}},
        [steps],
    )


def _model(members: int, layers: int, data: TensorDict, epochs: int) -> GaussianEnsemble:
    torch.manual_seed(0)
    model = GaussianEnsemble(OBS, ACT, members=members, elites=members, hidden_layers=layers)
    EnsembleTrainer(model, max_epochs=epochs).fit(data, generator=torch.Generator().manual_seed(0))
    return model


def _ms(fn, repeat: int) -> float:
    """Median milliseconds of ``fn`` after one warm-up call."""
    return 1000 * seconds(fn, repeat=repeat, warmup=1)


def _plain(generator: torch.Generator, population: int = POP, **kw) -> CEMOptimizer:
    # TorchRL's algorithm: mean 0, std 1, no momentum, no warm start, white noise.
    return CEMOptimizer(
        H,
        -torch.ones(ACT),
        torch.ones(ACT),
        population=population,
        elites=min(TOPK, population // 2),
        iterations=ITERS,
        momentum=0.0,
        init_std=1.0,
        warm_start=False,
        generator=generator,
        **kw,
    )


def _torchrl_ms(model: GaussianEnsemble, obs: torch.Tensor, repeat: int) -> float:
    env = ModelEnv(model, -torch.ones(ACT), torch.ones(ACT), mode="mean")
    planner = CEMPlanner(env, planning_horizon=H, optim_steps=ITERS, num_candidates=POP, top_k=TOPK)
    td = TensorDict({keys.OBSERVATION: obs}, [])
    with torch.no_grad():
        return _ms(lambda: planner(td.clone()), repeat)


def _equal_work(
    label: str,
    model: GaussianEnsemble,
    obs: torch.Tensor,
    repeat: int,
    peak: float,
    compile: bool = False,
) -> list[Result]:
    objective = ModelReturn(model, deterministic=True, compile=compile)
    opt = _plain(torch.Generator().manual_seed(0))
    opt.optimize(lambda a: objective(obs, a))  # a compiled loop pays its compile here
    ours = _ms(lambda: opt.optimize(lambda a: objective(obs, a)), repeat)
    theirs = _torchrl_ms(model, obs, repeat)
    if compile:
        return [
            Result(
                f"planner/cem_fp32_{label}_compiled",
                "ms/action",
                ours,
                theirs,
                "TorchRL CEMPlanner on ModelEnv (same model, same work)",
                theirs / ours,
                "planner.compile=true (compile time not counted)",
            )
        ]
    rows = ITERS * POP * H * model.members
    flops = rows * sum(
        2 * lyr.in_features * lyr.out_features for lyr in [*model.layers, model.head]
    )
    rate = flops / (ours / 1000) / 1e9
    return [
        Result(
            f"planner/cem_fp32_{label}",
            "ms/action",
            ours,
            theirs,
            "TorchRL CEMPlanner on ModelEnv (same model, same work)",
            theirs / ours,
            f"pop {POP}, H {H}, {ITERS} iters, top-k {TOPK}, {model.members} member(s)",
        ),
        Result(
            f"planner/flops_{label}",
            "GFLOP/s",
            rate,
            peak,
            "float32 matmul on this machine",
            rate / peak,
            "model FLOP rate during our planning, share of the matmul ceiling",
        ),
    ]


def _plan_value(
    opt: CEMOptimizer, obs: torch.Tensor, objective: ModelReturn, judge: ModelReturn
) -> tuple[float, int]:
    plan = opt.optimize(lambda a: objective(obs, a))
    return float(judge(obs, plan.actions[None])), plan.evaluations


def run(quick: bool = False) -> list[Result]:
    """The planner entries of the performance issue."""
    torch.manual_seed(0)
    repeat = 3 if quick else 5
    data = _data(2000 if quick else 10_000)
    starts = data[keys.OBSERVATION][torch.arange(0, data.shape[0], data.shape[0] // 4)[:4]]
    peak = matmul_gflops(2048 if quick else 4096)
    paper = _model(1, 2, data, epochs=3 if quick else 20)
    results = _equal_work("paper_model", paper, starts[0], repeat, peak)
    if not quick:
        results += _equal_work("paper_model", paper, starts[0], repeat, peak, compile=True)
        ensemble = _model(7, 4, data, epochs=10)
        results += _equal_work("ensemble", ensemble, starts[0], repeat, peak)
        results += _equal_work("ensemble", ensemble, starts[0], repeat, peak, compile=True)
        e32 = ModelReturn(ensemble, deterministic=True)
        e16 = ModelReturn(ensemble, deterministic=True, dtype=torch.bfloat16)
        o32, o16 = (_plain(torch.Generator().manual_seed(0)) for _ in range(2))
        ms32 = _ms(lambda: o32.optimize(lambda a: e32(starts[0], a)), repeat)
        ms16 = _ms(lambda: o16.optimize(lambda a: e16(starts[0], a)), repeat)
        p32 = o32.optimize(lambda a: e32(starts[0], a)).actions
        p16 = o16.optimize(lambda a: e16(starts[0], a)).actions
        v32, v16 = float(e32(starts[0], p32[None])), float(e32(starts[0], p16[None]))
        gap = abs(v16 - v32) / max(abs(v32), 1e-6)
        results.append(
            Result(
                "planner/bf16_ensemble",
                "ms/action",
                ms16,
                ms32,
                "our float32 planning (7 x 4x200 ensemble)",
                ms32 / ms16,
                f"planned returns differ by {100 * gap:.1f}% (one state)",
            )
        )

    # iCEM: evaluations to reach plain CEM's planned return (paper model, cold start).
    objective = ModelReturn(paper, deterministic=True)
    judge = objective
    seeds = range(2 if quick else 4)

    def quality(make) -> tuple[float, float]:
        values, evals = [], []
        for obs in starts:
            for s in seeds:
                v, e = _plan_value(make(torch.Generator().manual_seed(s)), obs, objective, judge)
                values.append(v)
                evals.append(e)
        return sum(values) / len(values), sum(evals) / len(evals)

    target, cem_evals = quality(lambda g: _plain(g))

    def icem(g: torch.Generator, pop: int) -> CEMOptimizer:
        return CEMOptimizer(
            H,
            -torch.ones(ACT),
            torch.ones(ACT),
            population=pop,
            elites=max(pop // 10, 4),
            iterations=ITERS,
            momentum=0.1,
            init_std=0.5,
            noise_beta=2.0,
            population_decay=1.25,
            keep_elites=0.3,
            warm_start=False,
            generator=g,
        )

    best_pop, icem_value, icem_evals = POP, target, cem_evals
    for pop in (25, 50, 100, 200, 400):
        value, evals = quality(lambda g, pop=pop: icem(g, pop))
        if value >= target:
            best_pop, icem_value, icem_evals = pop, value, evals
            break
    results.append(
        Result(
            "planner/icem_evals",
            "model evaluations",
            icem_evals,
            cem_evals,
            f"plain CEM, population {POP}",
            cem_evals / icem_evals,
            f"iCEM population {best_pop} reaches planned return "
            f"{icem_value:.2f} vs CEM's {target:.2f} (cold start, "
            f"{len(starts)} states x {len(seeds)} seeds)",
        )
    )

    # bfloat16 network passes vs float32, same configuration.
    bf16 = ModelReturn(paper, deterministic=True, dtype=torch.bfloat16)
    obs = starts[0]
    opt32, opt16 = (
        _plain(torch.Generator().manual_seed(0)),
        _plain(torch.Generator().manual_seed(0)),
    )
    ms32 = _ms(lambda: opt32.optimize(lambda a: objective(obs, a)), repeat)
    ms16 = _ms(lambda: opt16.optimize(lambda a: bf16(obs, a)), repeat)
    v32 = sum(
        _plan_value(_plain(torch.Generator().manual_seed(s)), o, objective, judge)[0]
        for o in starts
        for s in seeds
    )
    v16 = sum(
        _plan_value(_plain(torch.Generator().manual_seed(s)), o, bf16, judge)[0]
        for o in starts
        for s in seeds
    )
    agree = abs(v16 - v32) / max(abs(v32), 1e-6)
    results.append(
        Result(
            "planner/bf16",
            "ms/action",
            ms16,
            ms32,
            "our float32 planning",
            ms32 / ms16,
            f"planned returns differ by {100 * agree:.1f}% (tolerance 5%)",
        )
    )

    # Equal quality: our best configuration vs TorchRL at population 400.
    use16 = agree < 0.05
    best_obj = bf16 if use16 else objective
    best = icem(torch.Generator().manual_seed(0), best_pop)
    ours = _ms(lambda: best.optimize(lambda a: best_obj(obs, a)), repeat)
    theirs = _torchrl_ms(paper, obs, repeat)
    results.append(
        Result(
            "planner/equal_quality",
            "ms/action",
            ours,
            theirs,
            "TorchRL CEMPlanner, population 400 (paper model)",
            theirs / ours,
            f"ours: iCEM population {best_pop}, {'bfloat16' if use16 else 'float32'}",
        )
    )
    results.append(_eval_batched(data, quick))
    return results


def _eval_batched(data: TensorDict, quick: bool, n: int = 3) -> Result:
    """``planner/eval_batched``: ``n`` evaluation episodes as one batched env vs in turn.

    The CPU-scale recipes' planner (iCEM 64 x 15 x 3, sampled, on the 7-member 2 x 200
    ensemble's 5 elites) evaluates ``n`` HalfCheetah episodes: one at a time on one env
    (:func:`~fastslow.agents.evaluate.evaluate`, as before batching) and all at once on
    a TorchRL ``SerialEnv`` of ``n`` (:func:`~fastslow.agents.evaluate.evaluate_batch`,
    one planning call per step for all), same episode length, timed back to back.
    """
    import time

    from torchrl.envs import SerialEnv

    from fastslow.agents.evaluate import evaluate, evaluate_batch
    from fastslow.config import EnvConfig
    from fastslow.envs import make_env
    from fastslow.planners import PlannerPolicy

    steps = 20 if quick else 250
    torch.manual_seed(0)
    model = GaussianEnsemble(OBS, ACT, members=7, elites=5)
    EnsembleTrainer(model, max_epochs=2 if quick else 10).fit(
        data, generator=torch.Generator().manual_seed(0)
    )

    def policy() -> PlannerPolicy:
        opt = CEMOptimizer(
            15,
            -torch.ones(ACT),
            torch.ones(ACT),
            population=64,
            elites=8,
            iterations=3,
            noise_beta=2.0,
            population_decay=1.25,
            keep_elites=0.3,
            generator=torch.Generator().manual_seed(0),
        )
        return PlannerPolicy(opt, ModelReturn(model))

    cfg = EnvConfig(max_episode_steps=steps)
    one = make_env(cfg, seed=0, schedule=False)
    envs = [make_env(cfg, seed=1 + i, schedule=False) for i in range(n)]
    batch = SerialEnv(n, [(lambda e=e: e) for e in envs])
    start = time.perf_counter()
    evaluate(one, policy(), episodes=n, max_steps=steps)
    alone = time.perf_counter() - start
    start = time.perf_counter()
    evaluate_batch(batch, policy(), episodes=n, max_steps=steps)
    together = time.perf_counter() - start
    return Result(
        "planner/eval_batched",
        "s per evaluation",
        together,
        alone,
        f"{n} episodes one at a time (one env)",
        alone / together,
        f"{n} HalfCheetah episodes of {steps} steps, iCEM 64 x 15 x 3 on 5 elites; ours: "
        f"a SerialEnv of {n}, one batched plan per step",
    )
