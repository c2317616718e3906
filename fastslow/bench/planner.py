"""Planner benchmarks: ours vs TorchRL's ``CEMPlanner`` on the same model, same run.

- ``planner/cem_fp32_paper_model``, ``planner/cem_fp32_ensemble``: plain CEM at equal
  work (population 400, horizon 30, 5 iterations, top-k 64: as many candidates through
  the same network snapshot per step), ms per action; ``planner/flops_…``: the model
  FLOP rate during our planning as a share of the float32 matmul rate; ``…_compiled``:
  the same with ``planner.compile`` (the compile itself not counted).
- ``planner/icem_evals``: model evaluations iCEM needs to reach the planned return that
  our plain CEM (TorchRL's settings) reaches at population 400.
- ``planner/bf16``, ``planner/bf16_ensemble``: our planning with bfloat16 network
  passes vs float32.
- ``planner/equal_quality``: ms per action of our cheapest configuration whose
  measured planned return reaches TorchRL's measured planned return, vs TorchRL.
- ``planner/eval_batched``: batched planner evaluation vs one episode at a time.

The model is trained briefly on random HalfCheetah transitions so that the planning
problem has the structure of the real one.

**The TorchRL baseline.** TorchRL's ``CEMPlanner`` (unchanged: mean 0, std 1, no
momentum, no warm start, white noise) plans on :class:`_LeanModelEnv`, a baseline-only
``EnvBase`` whose ``_step`` is one call of the very network snapshot our
:class:`~fastslow.planners.ModelReturn` rolls out on (``ModelReturn.network()``: a
:class:`~fastslow.models.FoldedMeanModel` of the members used, normalisers folded in)
with the same member assignment (every candidate on each member used, TS-inf, returns
averaged over members). It pays none of what :class:`~fastslow.models.ModelEnv` adds
(``check_tensor``'s isfinite checks, ``GaussianEnsemble.predict``'s per-step member
weight gather and unfolded normalisers, ``mean`` mode's averaging of states). What still
differs, all of it TorchRL's planner itself:

- TorchRL's rollout machinery per step (``EnvBase.step``/``step_mdp``, a TensorDict per
  step holding done/terminated flags, the trajectory stacked at the end, the expanded
  start TensorDict cloned per iteration, rewards masked after ``done``);
- per step, the reward is averaged over the members (ours adds each step's rewards
  per member and averages once at the end: an ``[N]``-sized op per step);
- its elite std is the unbiased one (ours: biased), and our plain CEM also evaluates
  the final mean as a candidate in its last iteration (2,001 evaluations against
  TorchRL's 2,000 at population 400): negligible, and counted in ours' FLOPs.

**TorchRL's planned return** (``equal_quality``). ``CEMPlanner`` returns only the first
action of its final mean sequence. That sequence is, by TorchRL's algorithm, the mean
of the top-k candidates of its last iteration ranked by summed reward; the lean env
records the actions and rewards of the last rollout, :func:`_torchrl_plan` rebuilds the
mean sequence from them and checks that its first action is the action the planner
returned (an error otherwise). The sequence is then scored with the same
``ModelReturn`` that scores ours, from the same start states under the same seeds.
A configuration counts as reaching a target only if its measured mean planned return is
at least the target; if none does, the entry is marked ``failed`` with ratio ``None``
and reports the best return reached, never the target.

**FLOPs** count the matmuls our planning ran: every candidate evaluated
(``PlanResult.evaluations``), per step and member used, through the layers of the
network snapshot actually run (deterministic planning runs only the mean half of the
head, so the log-variance half is not counted).

Sizes: :data:`FULL` (the default), :data:`QUICK` (``--quick``) and :data:`TINY` (the
test suite's).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs import EnvBase
from torchrl.modules.planners import CEMPlanner

from fastslow import keys
from fastslow.bench.common import Result, matmul_gflops, seconds
from fastslow.models import EnsembleTrainer, FoldedMeanModel, GaussianEnsemble
from fastslow.planners import CEMOptimizer, ModelReturn

__all__ = ["FULL", "QUICK", "TINY", "Size", "run"]

OBS, ACT = 17, 6


@dataclass(frozen=True)
class Size:
    """How big a planner benchmark run is.

    Attributes:
        horizon: Planning horizon ``H``.
        population: Plain CEM's and TorchRL's candidates per iteration.
        iterations: CEM iterations per plan.
        top_k: Elites (TorchRL's ``top_k``).
        data_steps: Random HalfCheetah transitions the models train on.
        paper_epochs: Training epochs of the paper's single 2x200 model.
        ensemble_members: Members of the 4x200 ensemble (0: no ensemble entries).
        ensemble_epochs: Its training epochs.
        compile: Also run the ``…_compiled`` entries.
        repeat: Timed calls per figure (median).
        states: Start states the quality entries plan from.
        seeds: Seeds per start state.
        icem_populations: The iCEM populations tried, cheapest first.
        matmul_n: Side of the matmul that sets the FLOP ceiling.
        eval_steps: Episode length of ``planner/eval_batched``.
        eval_epochs: Training epochs of its ensemble.
    """

    horizon: int = 30
    population: int = 400
    iterations: int = 5
    top_k: int = 64
    data_steps: int = 10_000
    paper_epochs: int = 20
    ensemble_members: int = 7
    ensemble_epochs: int = 10
    compile: bool = True
    repeat: int = 5
    states: int = 4
    seeds: int = 4
    icem_populations: tuple[int, ...] = (25, 50, 100, 200, 400)
    matmul_n: int = 4096
    eval_steps: int = 250
    eval_epochs: int = 10


#: ``fastslow bench --only planner``.
FULL = Size()
#: ``--quick``: the paper model only, shorter training, fewer seeds.
QUICK = replace(
    FULL,
    data_steps=2000,
    paper_epochs=3,
    ensemble_members=0,
    compile=False,
    repeat=3,
    seeds=2,
    matmul_n=2048,
    eval_steps=20,
    eval_epochs=2,
)
#: The test suite's: every entry but the compiled ones, in seconds.
TINY = replace(
    QUICK,
    horizon=4,
    population=32,
    iterations=2,
    top_k=8,
    data_steps=300,
    paper_epochs=1,
    ensemble_members=2,
    ensemble_epochs=1,
    repeat=1,
    states=2,
    seeds=1,
    icem_populations=(8, 16, 32),
    matmul_n=256,
    eval_steps=3,
    eval_epochs=1,
)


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


def _ms(fn: Callable[[], object], repeat: int) -> float:
    """Median milliseconds of ``fn`` after one warm-up call."""
    return 1000 * seconds(fn, repeat=repeat, warmup=1)


def _plain(size: Size, generator: torch.Generator) -> CEMOptimizer:
    """Our CEM with TorchRL's settings: mean 0, std 1, no momentum, no warm start."""
    return CEMOptimizer(
        size.horizon,
        -torch.ones(ACT),
        torch.ones(ACT),
        population=size.population,
        elites=min(size.top_k, size.population // 2),
        iterations=size.iterations,
        momentum=0.0,
        init_std=1.0,
        warm_start=False,
        generator=generator,
    )


def _icem(size: Size, generator: torch.Generator, population: int) -> CEMOptimizer:
    """Our iCEM (colored noise, decay, kept elites), cold start."""
    return CEMOptimizer(
        size.horizon,
        -torch.ones(ACT),
        torch.ones(ACT),
        population=population,
        elites=max(population // 10, 4),
        iterations=size.iterations,
        momentum=0.1,
        init_std=0.5,
        noise_beta=2.0,
        population_decay=1.25,
        keep_elites=0.3,
        warm_start=False,
        generator=generator,
    )


def _plan_ms(opt: CEMOptimizer, objective: ModelReturn, obs: Tensor, repeat: int) -> float:
    """Median ms of one cold-start plan (the optimizer reset before each, as when scored)."""

    def plan() -> None:
        opt.reset()
        opt.optimize(lambda a: objective(obs, a))

    return _ms(plan, repeat)


def _flops_per_row(network: GaussianEnsemble | FoldedMeanModel) -> int:
    """Matmul FLOPs of one model step on one row, through the layers ``network`` runs."""
    if isinstance(network, FoldedMeanModel):  # the mean half of the head only
        shapes = [w.shape[-2:] for w in [*network.weights, network.head_w]]
    else:  # a sampled rollout runs the whole head (mean and log-variance)
        shapes = [lyr.weight.shape[-2:] for lyr in [*network.layers, network.head]]
    return sum(2 * int(i) * int(o) for i, o in shapes)


class _LeanModelEnv(EnvBase):
    """Baseline only: a TorchRL env stepping our planner's network snapshot, nothing else.

    The observation holds one state per member used, ``[M, obs_dim]``: every candidate
    runs on each of the ``M`` members of ``objective.network()`` (as
    :class:`~fastslow.planners.ModelReturn` rolls out), and the reward is the members'
    mean. No input checks, no member gather, no normaliser passes beyond ours. While
    :attr:`trace` is a list, each step's ``(action, reward)`` is appended to it (off
    while timing).

    Args:
        objective: The deterministic objective whose snapshot the env steps.
        low: ``[act_dim]`` lower action bounds.
        high: ``[act_dim]`` upper action bounds.
    """

    def __init__(self, objective: ModelReturn, low: Tensor, high: Tensor) -> None:
        super().__init__(device=torch.device("cpu"), batch_size=torch.Size([]))
        if not objective.deterministic:
            raise ValueError("_LeanModelEnv: the baseline plans on the deterministic objective")
        self.objective = objective
        self.members = int(objective.members().numel())
        obs_dim = objective.model.obs_dim
        self.observation_spec = Composite(
            {keys.OBSERVATION: Unbounded(shape=(self.members, obs_dim))}
        )
        self.action_spec = Bounded(low=low, high=high, shape=(objective.model.act_dim,))
        self.reward_spec = Unbounded(shape=(1,))
        #: The snapshot stepped, taken once (ours checks its version once per batch of
        #: candidates; the benchmark's model does not change while planning).
        self.network = objective.network()
        self.trace: list[tuple[Tensor, Tensor]] | None = None

    @property
    def batch_locked(self) -> bool:
        """Unlocked, as TorchRL's model-based envs: the planner expands the batch."""
        return False

    def start(self, obs: Tensor) -> TensorDict:
        """The planner's input for start state ``obs`` ``[obs_dim]``: one copy per member."""
        return TensorDict({keys.OBSERVATION: obs.expand(self.members, obs.shape[-1]).clone()}, [])

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        obs, act = tensordict.get(keys.OBSERVATION), tensordict.get(keys.ACTION)
        batch, (m, d) = obs.shape[:-2], obs.shape[-2:]
        x = obs.reshape(-1, m, d).transpose(0, 1)  # [M, N, D], as ours holds it
        a = act.reshape(1, -1, act.shape[-1]).expand(m, -1, -1)
        nxt, rew = self.network.step_members(x, a, None, deterministic=True)
        reward = (rew[0] if m == 1 else rew.mean(0)).reshape(*batch, 1)
        if self.trace is not None:
            self.trace.append((act, reward))
        done = torch.zeros(*batch, 1, dtype=torch.bool)
        return TensorDict(
            {
                keys.OBSERVATION: nxt.transpose(0, 1).reshape(*batch, m, d),
                keys.REWARD: reward,
                keys.DONE: done,
                keys.TERMINATED: done.clone(),
            },
            batch,
        )

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: object) -> TensorDictBase:
        raise NotImplementedError("_LeanModelEnv: the planner starts from given states")

    def _set_seed(self, seed: int | None) -> None:
        if seed is not None:
            torch.manual_seed(seed)


def _torchrl(objective: ModelReturn, size: Size) -> tuple[CEMPlanner, _LeanModelEnv]:
    env = _LeanModelEnv(objective, -torch.ones(ACT), torch.ones(ACT))
    planner = CEMPlanner(
        env,
        planning_horizon=size.horizon,
        optim_steps=size.iterations,
        num_candidates=size.population,
        top_k=size.top_k,
    )
    return planner, env


def _torchrl_ms(planner: CEMPlanner, env: _LeanModelEnv, obs: Tensor, repeat: int) -> float:
    td = env.start(obs)
    env.trace = None
    with torch.no_grad():
        return _ms(lambda: planner(td.clone()), repeat)


def _torchrl_plan(planner: CEMPlanner, env: _LeanModelEnv, obs: Tensor, seed: int) -> Tensor:
    """TorchRL's final mean sequence ``[H, A]`` for start state ``obs`` under ``seed``.

    Rebuilt from the last iteration's rollout as ``CEMPlanner.planning`` computes it (the
    top-k candidates by summed reward, averaged); its first action must be the one the
    planner returned.

    Args:
        planner: TorchRL's planner on ``env``.
        env: The lean env (its trace records the rollouts of this call).
        obs: ``[obs_dim]`` start state.
        seed: Seed of the global RNG the planner samples from (restored afterwards).

    Raises:
        RuntimeError: If it is not (TorchRL's planner no longer works this way).
    """
    env.trace = []
    try:
        with torch.no_grad(), torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)  # CEMPlanner samples from the global RNG
            action = planner(env.start(obs))[keys.ACTION]
        last = env.trace[-planner.planning_horizon :]
    finally:
        env.trace = None
    acts = torch.stack([a for a, _ in last], -2)  # [N, H, A]
    summed = torch.stack([r for _, r in last], -2).sum(-2, keepdim=True)  # [N, 1, 1]
    _, top = summed.topk(planner.top_k, dim=-3)
    seq = acts.gather(-3, top.expand(planner.top_k, *acts.shape[-2:])).mean(-3)
    if not torch.allclose(seq[0], action, atol=1e-6):
        raise RuntimeError(
            "planner bench: the rebuilt TorchRL plan does not start with the action "
            f"CEMPlanner returned ({seq[0].tolist()} vs {action.tolist()})"
        )
    return seq


def _cases(starts: Tensor, seeds: int) -> list[tuple[Tensor, int]]:
    return [(obs, s) for obs in starts for s in range(seeds)]


def _quality(
    make: Callable[[torch.Generator], CEMOptimizer],
    objective: ModelReturn,
    judge: ModelReturn,
    starts: Tensor,
    seeds: int,
) -> tuple[float, float]:
    """Mean planned return (scored by ``judge``) and mean evaluations, cold starts.

    Args:
        make: A fresh optimizer from a seeded generator (seed ``s`` for seed ``s``).
        objective: What the optimizer plans on.
        judge: What scores the planned sequence (the float32 objective).
        starts: ``[S, obs_dim]`` start states.
        seeds: Seeds per start state.
    """
    values: list[float] = []
    evals: list[int] = []
    for obs, s in _cases(starts, seeds):

        def score(a: Tensor, o: Tensor = obs) -> Tensor:
            return objective(o, a)

        plan = make(torch.Generator().manual_seed(s)).optimize(score)
        values.append(float(judge(obs, plan.actions[None])))
        evals.append(plan.evaluations)
    return sum(values) / len(values), sum(evals) / len(evals)


def _cem_reference(
    size: Size, objective: ModelReturn, starts: Tensor, seeds: int
) -> tuple[float, float]:
    """``icem_evals``' target: our plain CEM's mean planned return and evaluations."""
    return _quality(lambda g: _plain(size, g), objective, objective, starts, seeds)


def _torchrl_reference(
    planner: CEMPlanner, env: _LeanModelEnv, judge: ModelReturn, starts: Tensor, seeds: int
) -> float:
    """``equal_quality``'s target: TorchRL's mean planned return, scored by ``judge``."""
    values = [
        float(judge(obs, _torchrl_plan(planner, env, obs, s)[None]))
        for obs, s in _cases(starts, seeds)
    ]
    return sum(values) / len(values)


def _equal_work(
    label: str,
    model: GaussianEnsemble,
    obs: Tensor,
    size: Size,
    peak: float,
    compile: bool = False,
) -> list[Result]:
    objective = ModelReturn(model, deterministic=True, compile=compile)
    opt = _plain(size, torch.Generator().manual_seed(0))
    plan = opt.optimize(lambda a: objective(obs, a))  # a compiled loop pays its compile here
    ours = _plan_ms(opt, objective, obs, size.repeat)
    planner, env = _torchrl(objective, size)
    theirs = _torchrl_ms(planner, env, obs, size.repeat)
    work = f"pop {size.population}, H {size.horizon}, {size.iterations} iters, top-k {size.top_k}"
    baseline = "TorchRL CEMPlanner on a lean env stepping our network snapshot"
    if compile:
        return [
            Result(
                f"planner/cem_fp32_{label}_compiled",
                "ms/action",
                ours,
                theirs,
                baseline,
                theirs / ours,
                f"{work}; planner.compile=true (compile time not counted)",
                measured={"ours_ms": ours, "torchrl_ms": theirs},
            )
        ]
    network = objective.network()
    members = int(objective.members().numel())
    flops = plan.evaluations * size.horizon * members * _flops_per_row(network)
    rate = flops / (ours / 1000) / 1e9
    return [
        Result(
            f"planner/cem_fp32_{label}",
            "ms/action",
            ours,
            theirs,
            baseline,
            theirs / ours,
            f"{work}, {members} member(s)",
            measured={"ours_ms": ours, "torchrl_ms": theirs},
        ),
        Result(
            f"planner/flops_{label}",
            "GFLOP/s",
            rate,
            peak,
            "float32 matmul on this machine",
            rate / peak,
            f"model FLOP rate during our planning (planner/cem_fp32_{label}'s ours), share "
            "of the matmul ceiling; mean half of the head only (deterministic)",
            measured={
                "flops_per_plan": float(flops),
                "evaluations": float(plan.evaluations),
                "members": float(members),
                "ours_ms": ours,
                "peak_gflops": peak,
            },
        ),
    ]


def _reached(
    name: str,
    unit: str,
    tried: list[tuple[str, float, float]],
    target: float,
    baseline: float,
    baseline_name: str,
    what: str,
) -> Result:
    """The entry for the first of ``tried`` reaching ``target``.

    Ratio ``baseline / cost``; if none reaches it, the entry is ``failed`` with ratio
    ``None``, ``ours`` the cost of the last configuration tried, and the note names the
    best return reached.

    Args:
        name: Entry name.
        unit: Unit of the costs.
        tried: ``(label, measured planned return, cost)`` per configuration, in the
            order tried; the last one's cost must be measured.
        target: The planned return to reach.
        baseline: The baseline's cost.
        baseline_name: What the baseline is.
        what: Whose return the target is, for the note.
    """
    hit = next((t for t in tried if t[1] >= target), None)
    best = max(tried, key=lambda t: t[1])
    if hit is None:
        return Result(
            name,
            unit,
            tried[-1][2],
            baseline,
            baseline_name,
            None,
            f"FAILED: none of {[t[0] for t in tried]} reached the target planned return "
            f"{target:.2f} ({what}); best {best[1]:.2f} ({best[0]}); ours: {tried[-1][0]}",
            measured={"target_return": target, "best_return": best[1]},
            failed=True,
        )
    label, value, cost = hit
    return Result(
        name,
        unit,
        cost,
        baseline,
        baseline_name,
        baseline / cost,
        f"ours: {label}, planned return {value:.2f} vs the target {target:.2f} ({what})",
        measured={"target_return": target, "ours_return": value},
    )


def _bf16(name: str, model: GaussianEnsemble, starts: Tensor, size: Size, seeds: int) -> Result:
    """bfloat16 vs float32 network passes, same configuration; returns judged in float32."""
    e32 = ModelReturn(model, deterministic=True)
    e16 = ModelReturn(model, deterministic=True, dtype=torch.bfloat16)
    obs = starts[0]
    ms32 = _plan_ms(_plain(size, torch.Generator().manual_seed(0)), e32, obs, size.repeat)
    ms16 = _plan_ms(_plain(size, torch.Generator().manual_seed(0)), e16, obs, size.repeat)
    v32 = _quality(lambda g: _plain(size, g), e32, e32, starts, seeds)[0]
    v16 = _quality(lambda g: _plain(size, g), e16, e32, starts, seeds)[0]
    gap = abs(v16 - v32) / max(abs(v32), 1e-6)
    return Result(
        name,
        "ms/action",
        ms16,
        ms32,
        f"our float32 planning ({model.members} x {len(model.layers)}x200)",
        ms32 / ms16,
        f"mean planned returns differ by {100 * gap:.1f}% ({len(starts)} state(s) x {seeds} "
        "seed(s); tolerance 5%)",
        measured={"fp32_return": v32, "bf16_return": v16, "fp32_ms": ms32, "bf16_ms": ms16},
    )


def run(quick: bool = False, *, size: Size | None = None) -> list[Result]:
    """The planner entries of the performance issue.

    Args:
        quick: Run at :data:`QUICK` instead of :data:`FULL`.
        size: Run at this size (overrides ``quick``).
    """
    size = size or (QUICK if quick else FULL)
    torch.manual_seed(0)
    data = _data(size.data_steps)
    step = max(data.shape[0] // size.states, 1)
    starts = data[keys.OBSERVATION][torch.arange(0, data.shape[0], step)[: size.states]]
    obs = starts[0]
    peak = matmul_gflops(size.matmul_n)
    paper = _model(1, 2, data, epochs=size.paper_epochs)
    results = _equal_work("paper_model", paper, obs, size, peak)
    if size.compile:
        results += _equal_work("paper_model", paper, obs, size, peak, compile=True)
    if size.ensemble_members:
        ensemble = _model(size.ensemble_members, 4, data, epochs=size.ensemble_epochs)
        results += _equal_work("ensemble", ensemble, obs, size, peak)
        if size.compile:
            results += _equal_work("ensemble", ensemble, obs, size, peak, compile=True)
        results.append(_bf16("planner/bf16_ensemble", ensemble, starts[:1], size, 1))
    results.append(_bf16("planner/bf16", paper, starts, size, size.seeds))

    # Quality on the paper model, cold starts, the same states and seeds throughout.
    judge = ModelReturn(paper, deterministic=True)
    bf16 = ModelReturn(paper, deterministic=True, dtype=torch.bfloat16)
    cases = f"{len(starts)} state(s) x {size.seeds} seed(s), cold start"
    icem: dict[tuple[int, bool], tuple[float, float]] = {}

    def icem_quality(pop: int, half: bool) -> tuple[float, float]:
        if (pop, half) not in icem:
            icem[pop, half] = _quality(
                lambda g: _icem(size, g, pop), bf16 if half else judge, judge, starts, size.seeds
            )
        return icem[pop, half]

    # iCEM: evaluations to reach our plain CEM's planned return.
    cem_value, cem_evals = _cem_reference(size, judge, starts, size.seeds)
    tried: list[tuple[str, float, float]] = []
    for pop in size.icem_populations:
        value, evals = icem_quality(pop, False)
        tried.append((f"iCEM population {pop}", value, evals))
        if value >= cem_value:
            break
    results.append(
        _reached(
            "planner/icem_evals",
            "model evaluations",
            tried,
            cem_value,
            cem_evals,
            f"our plain CEM, population {size.population}",
            f"our plain CEM's, {cases}",
        )
    )

    # Equal quality: our cheapest configuration reaching TorchRL's measured return.
    planner, env = _torchrl(judge, size)
    target = _torchrl_reference(planner, env, judge, starts, size.seeds)
    theirs = _torchrl_ms(planner, env, obs, size.repeat)
    tried = []
    for pop in size.icem_populations:
        # both dtypes' quality at this population; the faster of those reaching the
        # target counts (the last population's float32 is timed either way: a failure
        # reports its cost)
        last = pop == size.icem_populations[-1]
        here = []
        for half in (False, True):
            value = icem_quality(pop, half)[0]
            label = f"iCEM population {pop}, {'bfloat16' if half else 'float32'}"
            ms = math.nan
            if value >= target or (last and not half):
                opt = _icem(size, torch.Generator().manual_seed(0), pop)
                ms = _plan_ms(opt, bf16 if half else judge, obs, size.repeat)
            here.append((label, value, ms))
        reaching = sorted((t for t in here if t[1] >= target), key=lambda t: t[2])
        tried += reaching[:1] or [here[1], here[0]]  # a failure's last: population, float32
        if reaching:
            break
    results.append(
        _reached(
            "planner/equal_quality",
            "ms/action",
            tried,
            target,
            theirs,
            f"TorchRL CEMPlanner, population {size.population} (paper model, lean env)",
            f"TorchRL's, measured on {cases}",
        )
    )
    results.append(_eval_batched(data, quick, steps=size.eval_steps, epochs=size.eval_epochs))
    return results


def paper_icem(low: Tensor, high: Tensor, generator: torch.Generator) -> CEMOptimizer:
    """The CPU-scale recipes' iCEM (64 x 15 x 3, colored noise, decay, kept elites)."""
    return CEMOptimizer(
        15,
        low,
        high,
        population=64,
        elites=8,
        iterations=3,
        noise_beta=2.0,
        population_decay=1.25,
        keep_elites=0.3,
        generator=generator,
    )


def _eval_batched(
    data: TensorDict,
    quick: bool,
    n: int = 3,
    *,
    steps: int | None = None,
    epochs: int | None = None,
) -> Result:
    """``planner/eval_batched``: ``n`` evaluation episodes as one batched env vs in turn.

    The CPU-scale recipes' planner (iCEM 64 x 15 x 3, sampled, on the 7-member 2 x 200
    ensemble's 5 elites) evaluates ``n`` HalfCheetah episodes: one at a time on one env
    (:func:`~fastslow.agents.evaluate.evaluate`, as before batching) and all at once on
    a TorchRL ``SerialEnv`` of ``n`` (:func:`~fastslow.agents.evaluate.evaluate_batch`,
    one planning call per step for all), same episode length, timed back to back.

    Args:
        data: Transitions the ensemble trains on.
        quick: 20-step episodes and 2 training epochs instead of 250 and 10.
        n: Episodes (and envs of the batch).
        steps: Episode length (overrides ``quick``'s).
        epochs: Training epochs (overrides ``quick``'s).
    """
    import time

    from torchrl.envs import SerialEnv

    from fastslow.agents.evaluate import evaluate, evaluate_batch
    from fastslow.config import EnvConfig
    from fastslow.envs import make_env
    from fastslow.planners import PlannerPolicy

    steps = steps or (20 if quick else 250)
    torch.manual_seed(0)
    model = GaussianEnsemble(OBS, ACT, members=7, elites=5)
    EnsembleTrainer(model, max_epochs=epochs or (2 if quick else 10)).fit(
        data, generator=torch.Generator().manual_seed(0)
    )

    def policy() -> PlannerPolicy:
        opt = paper_icem(-torch.ones(ACT), torch.ones(ACT), torch.Generator().manual_seed(0))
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
