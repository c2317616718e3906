"""The planner: known optima, LQR, bounds, resets, priors, and composition with TorchRL."""

import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.envs import GymEnv, InitTracker, TransformedEnv

from fastslow import keys
from fastslow.models import EnsembleTrainer, GaussianEnsemble
from fastslow.planners import CEMOptimizer, ModelReturn, PlannerPolicy, PolicyPrior, ZeroPrior


def gen(seed=0):
    return torch.Generator().manual_seed(seed)


def bounds(a=2, lim=1.0):
    return -lim * torch.ones(a), lim * torch.ones(a)


ICEM = dict(noise_beta=2.0, population_decay=1.25, keep_elites=0.3)


@pytest.mark.parametrize("options", [{}, ICEM], ids=["cem", "icem"])
def test_finds_the_optimum_of_a_quadratic_over_sequences(options) -> None:
    target = torch.linspace(-0.8, 0.8, 10)[:, None].expand(10, 2) * torch.tensor([1.0, -0.5])
    opt = CEMOptimizer(
        10, *bounds(), population=500, elites=50, iterations=15, generator=gen(), **options
    )
    plan = opt.optimize(lambda a: -((a - target) ** 2).sum((1, 2)))
    assert (plan.actions - target).abs().max() < 0.05  # measured 0.003 (cem), 0.041 (icem)
    assert plan.value > -0.01


def lqr_problem():
    a = torch.tensor([[1.0, 0.1], [0.0, 1.0]])
    b = torch.tensor([[0.0], [0.1]])
    q, r = torch.eye(2), 0.1 * torch.eye(1)
    x0 = torch.tensor([1.0, 0.0])
    return a, b, q, r, x0


def lqr_optimal_cost(h: int) -> float:
    a, b, q, r, x0 = (t.double() for t in lqr_problem())
    p = q.clone()  # terminal cost on x_H: the sum runs over x_1..x_H
    for _ in range(h - 1):  # backward Riccati for costs x_{t+1}'Q x_{t+1} + u_t'R u_t
        k = torch.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)
        p = q + a.T @ p @ (a - b @ k)
    k = torch.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)
    pn = a.T @ p @ (a - b @ k)
    return float(x0 @ pn @ x0)


def lqr_return(actions: torch.Tensor) -> torch.Tensor:
    a, b, q, r, x0 = lqr_problem()
    x = x0.expand(actions.shape[0], 2)
    ret = torch.zeros(actions.shape[0])
    for t in range(actions.shape[1]):
        u = actions[:, t]
        x = x @ a.T + u @ b.T
        ret -= (x @ q * x).sum(-1) + (u @ r * u).sum(-1)
    return ret


@pytest.mark.parametrize("options", [{}, ICEM], ids=["cem", "icem"])
def test_reaches_the_lqr_optimum_with_the_true_model(options) -> None:
    h = 20
    best = -lqr_optimal_cost(h)
    opt = CEMOptimizer(
        h, *bounds(1, 5.0), population=500, elites=50, iterations=10, generator=gen(), **options
    )
    plan = opt.optimize(lqr_return)
    achieved = float(lqr_return(plan.actions[None]))
    assert achieved <= best + 1e-6  # nothing beats the optimum: the oracle is right
    assert achieved > best * 1.03, (achieved, best)  # within 3 % of the LQR cost


def test_never_leaves_the_action_bounds() -> None:
    low, high = torch.tensor([-0.5, 0.0]), torch.tensor([0.2, 3.0])
    seen = []

    def wants_out(a: torch.Tensor) -> torch.Tensor:  # reward grows outside the bounds
        seen.append(a.clone())
        return (a**2).sum((1, 2)) * 100

    opt = CEMOptimizer(
        6,
        low,
        high,
        population=100,
        elites=10,
        iterations=4,
        init_std=50.0,
        generator=gen(),
        **ICEM,
    )
    for _ in range(3):
        plan = opt.optimize(
            wants_out,
            prior_mean=torch.full((6, 2), 10.0),
            prior_samples=torch.full((5, 6, 2), -10.0),
        )
        for a in (*seen, plan.actions[None]):
            assert (a >= low).all() and (a <= high).all()


def test_kept_elites_and_warm_start_are_reset_at_episode_start() -> None:
    first_batches = []

    def obj(a):
        first_batches.append(a)
        return -((a - 0.9) ** 2).sum((1, 2))

    opt = CEMOptimizer(
        5, *bounds(1), population=200, elites=20, iterations=3, keep_elites=0.5, generator=gen()
    )
    opt.optimize(obj)
    assert opt.warm_mean is not None and opt.kept_elites is not None
    assert opt.warm_mean[0, 0] > 0.5  # the shifted plan heads for 0.9
    opt.reset()
    assert opt.warm_mean is None and opt.kept_elites is None
    first_batches.clear()
    opt.optimize(obj)
    start = first_batches[0]
    assert start.shape[0] == 200  # no kept elites joined the first iteration
    assert abs(float(start.mean())) < 0.1  # sampled around the centre, not the old plan


def test_planner_policy_resets_on_is_init() -> None:
    model = GaussianEnsemble(3, 1, members=2, elites=2, hidden_size=8)
    opt = CEMOptimizer(4, *bounds(1), population=16, elites=4, iterations=1, keep_elites=0.5)
    policy = PlannerPolicy(opt, ModelReturn(model))

    def td(init):
        return TensorDict(
            {
                keys.OBSERVATION: torch.zeros(3),
                keys.IS_INIT: torch.tensor([init]),
            },
            [],
        )

    policy(td(True))
    assert opt.warm_mean is not None
    calls = []
    original = opt.reset
    opt.reset = lambda envs=None: (calls.append(1), original(envs))[1]
    policy(td(False))
    assert calls == []
    policy(td(True))
    assert calls == [1]


def test_an_optimal_prior_is_returned() -> None:
    target = torch.rand(8, 2, generator=gen(1)) * 2 - 1

    def obj(a):
        return -((a - target) ** 2).sum((1, 2))

    best = CEMOptimizer(
        8, *bounds(), population=100, elites=10, iterations=3, result="best", generator=gen()
    )
    assert torch.equal(best.optimize(obj, prior_mean=target).actions, target)
    mean = CEMOptimizer(
        8, *bounds(), population=100, elites=10, iterations=3, init_std=0.05, generator=gen()
    )
    assert (mean.optimize(obj, prior_mean=target).actions - target).abs().max() < 0.02


def test_colored_noise_is_smoother_with_higher_beta() -> None:
    from fastslow.planners import colored_noise

    def lag1(beta):
        x = colored_noise(beta, (5000,), 30, generator=gen())
        return float((x[:, 1:] * x[:, :-1]).mean()), float(x.std())

    (c0, s0), (c2, s2) = lag1(0.0), lag1(2.0)
    assert abs(c0) < 0.03 and c2 > 0.8
    assert abs(s0 - 1) < 0.03 and abs(s2 - 1) < 0.03


def step_model():
    # x' = x + a, reward = -x'^2: from x = 1 the best first action is -1.
    g = gen(0)
    obs = torch.rand(4000, 1, generator=g) * 4 - 2
    act = torch.rand(4000, 1, generator=g) * 2 - 1
    data = TensorDict(
        {
            keys.OBSERVATION: obs,
            keys.ACTION: act,
            keys.NEXT: {keys.OBSERVATION: obs + act, keys.REWARD: -((obs + act) ** 2)},
        },
        [4000],
    )
    torch.manual_seed(0)
    model = GaussianEnsemble(1, 1, members=3, elites=2, hidden_size=64)
    EnsembleTrainer(model, max_epochs=60).fit(data, generator=g)
    return model


def test_model_return_ranks_sequences_and_bf16_agrees() -> None:
    model = step_model()
    obs = torch.ones(1)
    good = torch.tensor([[-1.0], [0.0], [0.0]])[None]
    bad = torch.tensor([[1.0], [1.0], [0.0]])[None]
    j = ModelReturn(model, particles=4, deterministic=True)
    assert j(obs, good) > j(obs, bad) + 5.0  # truth: 0 vs -4 - 9 - 9
    assert float(j(obs, good)) == pytest.approx(0.0, abs=0.3)
    cands = torch.rand(64, 3, 1, generator=gen(2)) * 2 - 1
    fp32 = j(obs, cands)
    bf16 = ModelReturn(model, particles=4, deterministic=True, dtype=torch.bfloat16)(obs, cands)
    assert (bf16 - fp32).abs().max() < 0.05 * fp32.abs().max()
    # sampled planning runs on a bfloat16 snapshot of the elites: same noise, close returns
    sampled = {}
    for dtype in (torch.float32, torch.bfloat16):
        torch.manual_seed(3)
        sampled[dtype] = ModelReturn(model, particles=4, dtype=dtype)(obs, cands)
    gap = (sampled[torch.bfloat16] - sampled[torch.float32]).abs().max()
    assert gap < 0.05 * sampled[torch.float32].abs().max()


def test_planner_on_a_learned_model_picks_the_optimal_action() -> None:
    model = step_model()
    priors = (ZeroPrior(), PolicyPrior(model, lambda o: -o.clamp(-1, 1), horizon=3))
    for prior, bound in zip(priors, (-0.75, -0.9), strict=True):
        opt = CEMOptimizer(
            3, *bounds(1), population=200, elites=20, iterations=5, generator=gen(), **ICEM
        )
        policy = PlannerPolicy(opt, ModelReturn(model, particles=2), prior)
        # five plans from x = 1 (fresh episodes: new draws). Measured over 8 draws:
        # plain iCEM -0.77..-0.85 (median -0.80; -0.79..-0.82 on the model fitted with a
        # redrawn holdout: the objective is flat, a first action of -0.8 and a second of
        # -0.2 score nearly as well), the SAC prior -0.92..-0.99.
        plans = [
            policy(
                TensorDict(
                    {
                        keys.OBSERVATION: torch.ones(1),
                        keys.IS_INIT: torch.ones(1, dtype=torch.bool),
                    },
                    [],
                )
            )
            for _ in range(5)
        ]
        actions = torch.tensor([td[keys.ACTION].item() for td in plans])
        assert actions.median() < bound, actions
        assert all(td[PlannerPolicy.RETURN].item() > -1.0 for td in plans)


def test_planner_policy_runs_in_a_torchrl_collector() -> None:
    env = TransformedEnv(GymEnv("Pendulum-v1"), InitTracker())
    model = GaussianEnsemble(3, 1, members=2, elites=2, hidden_size=16)
    low, high = env.action_spec.space.low, env.action_spec.space.high
    policy = PlannerPolicy(
        CEMOptimizer(5, low, high, population=32, elites=4, iterations=2), ModelReturn(model)
    )
    collector = Collector(env, policy, frames_per_batch=20, total_frames=20)
    batch = next(iter(collector))
    collector.shutdown()
    assert batch.shape == (20,)
    assert (batch[keys.ACTION] >= low).all() and (batch[keys.ACTION] <= high).all()
    assert batch[PlannerPolicy.RETURN].shape == (20, 1)
    assert math.isfinite(float(batch[PlannerPolicy.ELITE_STD].mean()))


def test_bad_input_is_named() -> None:
    model = GaussianEnsemble(3, 1, members=2, elites=2, hidden_size=8)
    policy = PlannerPolicy(
        CEMOptimizer(4, *bounds(1), population=8, elites=2, iterations=1), ModelReturn(model)
    )
    with pytest.raises(ValueError, match=r"PlannerPolicy.*observation"):
        policy(TensorDict({keys.OBSERVATION: torch.zeros(5)}, []))
    with pytest.raises(ValueError, match="non-finite"):
        policy(TensorDict({keys.OBSERVATION: torch.tensor([0.0, float("nan"), 0.0])}, []))
    with pytest.raises(ValueError, match="elites"):
        CEMOptimizer(4, *bounds(1), population=8, elites=9)
    with pytest.raises(ValueError, match="prior_mean"):
        CEMOptimizer(4, *bounds(1), population=8, elites=2).optimize(
            lambda a: a.sum((1, 2)), prior_mean=torch.zeros(3, 1)
        )


def _batch_planner(model, seed: int, prior=None) -> PlannerPolicy:
    opt = CEMOptimizer(
        5, *bounds(1), population=32, elites=4, iterations=3, generator=gen(seed), **ICEM
    )
    return PlannerPolicy(opt, ModelReturn(model, deterministic=True), prior)


def test_a_batch_of_envs_plans_each_env_as_it_would_alone() -> None:
    """One batched optimization; per-env warm starts, kept elites, resets and RNGs."""
    torch.manual_seed(0)
    model = GaussianEnsemble(3, 1, members=3, elites=2, hidden_size=16)
    for prior in (None, PolicyPrior(model, lambda o: torch.tanh(o[:, :1]), horizon=5)):
        batched = _batch_planner(model, 0, prior)
        stride = CEMOptimizer.ENV_SEED_STRIDE
        alone = [_batch_planner(model, stride * i, prior) for i in range(2)]
        obs = torch.randn(4, 2, 3)
        inits = torch.tensor([[True, True], [False, False], [False, True], [False, False]])
        for t in range(4):  # env 1 starts a new episode at t = 2, env 0 does not
            td = TensorDict({keys.OBSERVATION: obs[t], keys.IS_INIT: inits[t, :, None]}, [2])
            out = batched(td)
            for i in range(2):
                one = alone[i](
                    TensorDict(
                        {keys.OBSERVATION: obs[t, i], keys.IS_INIT: inits[t, i].reshape(1)}, []
                    )
                )
                assert torch.allclose(out[keys.ACTION][i], one[keys.ACTION], atol=1e-5), (t, i)
                assert torch.allclose(
                    out[PlannerPolicy.RETURN][i], one[PlannerPolicy.RETURN], atol=1e-5
                )
        assert batched.optimizer.kept_elites is not None  # iCEM kept elites per env
        state = batched.optimizer.state_dict()
        assert len(state["generators"]) == len(state["means"]) == 2


def test_fast_slow_policy_plans_a_serial_env_of_two_per_env() -> None:
    """The fast-slow policy in slow mode on a TorchRL SerialEnv of 2: each env's plan is
    the plan of a single-env planner with that env's seed."""
    from torchrl.envs import SerialEnv

    from fastslow.config import EnvConfig
    from fastslow.envs import make_env
    from fastslow.sac import make_sac
    from fastslow.switching import FastSlowPolicy

    cfg = EnvConfig(name="fastslow/PointMass-v0", max_episode_steps=20)
    env = SerialEnv(2, lambda: make_env(cfg))
    env.set_seed(0)
    torch.manual_seed(0)
    obs_dim = env.observation_spec[keys.OBSERVATION].shape[-1]
    low, high = env.action_spec.space.low[0].float(), env.action_spec.space.high[0].float()
    model = GaussianEnsemble(obs_dim, low.numel(), members=3, elites=2, hidden_size=16)
    sac = make_sac(obs_dim, low, high, hidden_size=16)

    def planner(seed: int) -> PlannerPolicy:
        opt = CEMOptimizer(
            5, low, high, population=32, elites=4, iterations=2, generator=gen(seed), **ICEM
        )
        prior = PolicyPrior(model, sac.act, horizon=5)
        return PlannerPolicy(opt, ModelReturn(model, deterministic=True), prior)

    policy = FastSlowPolicy(sac.fast_actor, planner(0), mode="slow")
    alone = [planner(CEMOptimizer.ENV_SEED_STRIDE * i) for i in range(2)]
    rollout = env.rollout(6, policy, break_when_any_done=False)
    assert rollout.batch_size == (2, 6) and (rollout[keys.MODE] == 1).all()
    for i in range(2):
        for t in range(6):
            step = rollout[i, t]
            one = alone[i](
                TensorDict(
                    {keys.OBSERVATION: step[keys.OBSERVATION], keys.IS_INIT: step[keys.IS_INIT]},
                    [],
                )
            )
            assert torch.allclose(step[keys.ACTION], one[keys.ACTION], atol=1e-5), (i, t)
    env.close()


def test_the_policy_prior_rolls_out_on_an_elite_snapshot_equal_to_the_ensemble_mean() -> None:
    """``PolicyPrior`` rolls out on a snapshot of the elites, not gathering their weights
    per step: bitwise the sequence of ``predict(mode="mean")`` on the ensemble, kept while
    the model is unchanged, refreshed when its elites, weights or normalisers change."""
    torch.manual_seed(0)
    model = GaussianEnsemble(3, 2, members=4, elites=3, hidden_size=32)
    model.fit_normalizers(torch.randn(50, 5) * 3 + 1, torch.randn(50, 4) * 2)
    act = lambda o: torch.tanh(o[:, :2])  # noqa: E731

    def reference(obs: torch.Tensor) -> torch.Tensor:
        actions = []
        for _ in range(6):
            a = act(obs)
            actions.append(a)
            obs, _ = model.predict(obs, a, mode="mean")
        return torch.stack(actions, 1)

    prior = PolicyPrior(model, act, horizon=6)
    obs = torch.randn(5, 3)
    assert torch.equal(prior(obs), reference(obs))
    snapshot = prior.elite_snapshot()
    copied = snapshot.layers[0].weight._version
    prior(obs)
    assert prior.elite_snapshot() is snapshot  # nothing changed: not copied again
    assert snapshot.layers[0].weight._version == copied
    model.set_elites(torch.tensor([3, 0, 1]))
    assert torch.equal(prior(obs), reference(obs))
    with torch.no_grad():
        model.layers[0].weight.mul_(1.5)
    assert torch.equal(prior(obs[0]), reference(obs[:1])[0])
    assert torch.equal(snapshot.layers[0].weight, model.layers[0].weight[model.elite_idx])
    model.fit_normalizers(torch.randn(50, 5), torch.randn(50, 4) * 5)  # buffers only
    assert torch.equal(prior(obs), reference(obs))
    assert torch.equal(snapshot.out_std, model.out_std)
    model.out_std = model.out_std * 2  # a buffer replaced, not changed in place
    assert torch.equal(prior(obs), reference(obs))
