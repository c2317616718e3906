"""The dynamics model: fits known systems, weights move the fit, calibrated, composable."""

import gymnasium as gym
import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.envs.utils import check_env_specs
from torchrl.modules.planners import CEMPlanner

from fastslow import keys
from fastslow.models import (
    DynamicsModule,
    EnsembleTrainer,
    GaussianEnsemble,
    ModelEnv,
    model_error_by_source,
    plot_model_error,
    recency_weights,
)


def gen(seed: int = 0) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def batch(obs, act, nxt, rew) -> TensorDict:
    return TensorDict(
        {
            keys.OBSERVATION: obs,
            keys.ACTION: act,
            keys.NEXT: {keys.OBSERVATION: nxt, keys.REWARD: rew},
        },
        [obs.shape[0]],
    )


A = torch.tensor([[0.9, 0.2], [-0.2, 0.9]])
B = torch.tensor([[0.0], [0.3]])


def linear(n: int, a: torch.Tensor = A, seed: int = 0) -> TensorDict:
    g = gen(seed)
    obs = torch.randn(n, 2, generator=g)
    act = torch.rand(n, 1, generator=g) * 2 - 1
    nxt = obs @ a.T + act @ B.T
    rew = -(obs**2).sum(-1, keepdim=True) - 0.1 * act**2
    return batch(obs, act, nxt, rew)


def fit(data, weights=None, *, members=5, elites=3, hidden=64, epochs=60, **kw):
    torch.manual_seed(0)
    model = GaussianEnsemble(
        data[keys.OBSERVATION].shape[-1],
        data[keys.ACTION].shape[-1],
        members=members,
        elites=elites,
        hidden_size=hidden,
    )
    result = EnsembleTrainer(model, max_epochs=epochs, **kw).fit(data, weights, generator=gen())
    return model, result


def test_fits_a_known_linear_system() -> None:
    model, _ = fit(linear(4000))
    test = linear(1000, seed=1)
    nxt, rew = model.predict(test[keys.OBSERVATION], test[keys.ACTION], mode="mean")
    state_rmse = (nxt - test[keys.NEXT, keys.OBSERVATION]).pow(2).mean().sqrt()
    reward_rmse = (rew - test[keys.NEXT, keys.REWARD]).pow(2).mean().sqrt()
    assert state_rmse < 0.01  # measured 0.0005; the next state's std is ~1
    assert reward_rmse < 0.15  # measured 0.083; the reward's std is ~1.4


def pendulum(n: int, seed: int) -> TensorDict:
    env = gym.make("Pendulum-v1")
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    rows = []
    for t in range(n):
        a = rng.uniform(-2, 2, size=1).astype(np.float32)
        nxt, r, _, trunc, _ = env.step(a)
        rows.append((obs, a, nxt, [r]))
        obs = nxt
        if trunc or t % 50 == 49:
            obs, _ = env.reset(seed=int(rng.integers(1 << 30)))
    o, a, n2, r = (torch.tensor(np.array(x), dtype=torch.float32) for x in zip(*rows, strict=False))
    return batch(o, a, n2, r)


def test_fits_the_nonlinear_pendulum() -> None:
    model, _ = fit(pendulum(6000, seed=0), hidden=128, epochs=80)
    test = pendulum(1000, seed=1)
    nxt, rew = model.predict(test[keys.OBSERVATION], test[keys.ACTION], mode="mean")
    delta = test[keys.NEXT, keys.OBSERVATION] - test[keys.OBSERVATION]
    err = nxt - test[keys.NEXT, keys.OBSERVATION]
    # relative to how much the state moves in one step, per dimension
    rel = err.pow(2).mean(0).sqrt() / delta.std(0)
    assert rel.max() < 0.05, rel  # measured 0.005-0.015
    rew_rel = (rew - test[keys.NEXT, keys.REWARD]).pow(2).mean().sqrt() / test[
        keys.NEXT, keys.REWARD
    ].std()
    assert rew_rel < 0.2, rew_rel  # measured 0.093 (the angle wraps at +-pi)


def test_weights_move_the_fit_toward_the_upweighted_regime() -> None:
    old, new = linear(3000, seed=0), linear(3000, a=-A, seed=1)  # same inputs, other dynamics
    data = torch.cat([old, new])
    at = torch.cat([torch.zeros(3000), torch.full((3000,), 5000.0)])
    w = recency_weights(at, scheme="after_change", change_step=5000, new_weight=20.0)
    test = linear(500, seed=2)
    truth_old = test[keys.OBSERVATION] @ A.T + test[keys.ACTION] @ B.T
    truth_new = test[keys.OBSERVATION] @ (-A).T + test[keys.ACTION] @ B.T
    for weights, closer_to_new in ((None, None), (w, True)):
        model, _ = fit(data, weights)
        nxt, _ = model.predict(test[keys.OBSERVATION], test[keys.ACTION], mode="mean")
        d_old = (nxt - truth_old).pow(2).mean().sqrt()
        d_new = (nxt - truth_new).pow(2).mean().sqrt()
        if closer_to_new is None:  # unweighted: halfway, neither regime wins clearly
            assert abs(d_old - d_new) / (d_old + d_new) < 0.2
        else:
            assert d_new < 0.5 * d_old, (d_new, d_old)


def test_predicted_variance_grows_away_from_the_data() -> None:
    g = gen(0)
    obs = torch.rand(3000, 1, generator=g) * 2 - 1  # training inputs in [-1, 1]
    act = torch.rand(3000, 1, generator=g) * 2 - 1
    nxt = obs + 0.1 * torch.sin(3 * obs) + 0.1 * act + 0.01 * torch.randn(3000, 1, generator=g)
    model, _ = fit(batch(obs, act, nxt, torch.zeros(3000, 1)))
    out = model_error_by_source(
        model,
        {
            "inside": batch(
                torch.zeros(200, 1), torch.zeros(200, 1), torch.zeros(200, 1), torch.zeros(200, 1)
            ),
            "outside": batch(
                torch.full((200, 1), 5.0),
                torch.zeros(200, 1),
                torch.full((200, 1), 5.0),
                torch.zeros(200, 1),
            ),
        },
    )
    assert out["outside"]["pred_std"][0] > 3 * out["inside"]["pred_std"][0]


def test_early_stopping_stops_and_elites_are_the_best_holdout_members() -> None:
    data = linear(2000)
    model, result = fit(data, epochs=500, patience=3)
    assert result.stopped_early and result.epochs < 500
    order = sorted(range(model.members), key=lambda i: result.holdout_mse[i])
    assert result.elites == order[: model.num_elites]
    assert model.elites.tolist() == result.elites
    # the reported holdout errors are real: the worst member really is worse on fresh data
    test = linear(2000, seed=5)
    trainer = EnsembleTrainer(model)
    x = model.normalize_inputs(test[keys.OBSERVATION], test[keys.ACTION])
    y = model.targets(
        test[keys.OBSERVATION], test[keys.NEXT, keys.OBSERVATION], test[keys.NEXT, keys.REWARD]
    )
    mse, _ = trainer.evaluate(x, y)
    worst, best = order[-1], order[0]
    assert mse[worst] > mse[best]


def test_save_load_round_trip_predicts_identically(tmp_path) -> None:
    model, _ = fit(linear(1000), epochs=5)
    torch.save(model.state_dict(), tmp_path / "model.pt")
    clone = GaussianEnsemble(2, 1, members=5, elites=3, hidden_size=64)
    clone.load_state_dict(torch.load(tmp_path / "model.pt"))
    obs, act = torch.randn(64, 2), torch.rand(64, 1)
    for mode in ("mean", "random_member"):
        a = model.predict(obs, act, mode=mode, generator=gen(3))
        b = clone.predict(obs, act, mode=mode, generator=gen(3))
        assert torch.equal(a[0], b[0]) and torch.equal(a[1], b[1])
    assert torch.equal(clone.elites, model.elites)


def test_batched_members_equal_a_per_member_loop() -> None:
    model = GaussianEnsemble(3, 2, members=4, elites=2, hidden_size=16)
    x = torch.randn(4, 10, 5)
    mean, _logvar = model(x)
    for m in range(4):
        h = x[m]
        for layer in model.layers:
            h = nn.functional.silu(h @ layer.weight[m] + layer.bias[m])
        out = h @ model.head.weight[m] + model.head.bias[m]
        torch.testing.assert_close(mean[m], out[:, :4])


def test_member_subset_snapshot_predicts_as_the_members_and_leaves_the_rng_alone() -> None:
    torch.manual_seed(0)
    model = GaussianEnsemble(3, 1, members=5, elites=3, hidden_size=16)
    idx = torch.tensor([4, 0, 2])
    obs, act = torch.randn(3, 8, 3), torch.randn(3, 8, 1)
    state = torch.get_rng_state()
    sub = model.subset(idx)
    assert torch.equal(torch.get_rng_state(), state)  # resumed runs stay bitwise equal
    for det in (True, False):
        want = model.step_members(
            obs, act, idx, deterministic=det, generator=torch.Generator().manual_seed(1)
        )
        got = sub.step_members(
            obs, act, None, deterministic=det, generator=torch.Generator().manual_seed(1)
        )
        assert all(torch.equal(w, g) for w, g in zip(want, got, strict=True))
    # refreshed in place after the ensemble changes: the same object, the new weights
    with torch.no_grad():
        model.layers[0].weight.add_(1.0)
    again = model.subset(idx, out=sub)
    assert again is sub
    assert torch.equal(sub.layers[0].weight, model.layers[0].weight[idx])


def test_propagation_modes() -> None:
    model, _ = fit(linear(1000), epochs=5)
    obs, act = torch.randn(30, 2), torch.rand(30, 1)
    members = model.assign_members(30, gen(0))
    assert set(members.tolist()) == set(model.elites.tolist())
    assert torch.bincount(members).max() - torch.bincount(members)[model.elites].min() <= 1
    # fixed_member equals asking each member directly
    nxt, _ = model.predict(obs, act, mode="fixed_member", members=members, deterministic=True)
    for m in model.elites.tolist():
        rows = members == m
        ref, _ = model.step_members(
            obs[rows][None], act[rows][None], torch.tensor([m]), deterministic=True
        )
        torch.testing.assert_close(nxt[rows], ref[0])
    # unbalanced assignment takes the fallback path and gives the same answer
    uneven = torch.full((30,), int(model.elites[0]))
    uneven[:7] = int(model.elites[1])
    nxt_u, _ = model.predict(obs, act, mode="fixed_member", members=uneven, deterministic=True)
    ref0, _ = model.step_members(obs[None], act[None], model.elites[:1], deterministic=True)
    torch.testing.assert_close(nxt_u[7:], ref0[0, 7:])
    # mean mode is deterministic; sampling modes are not
    assert torch.equal(
        model.predict(obs, act, mode="mean")[0], model.predict(obs, act, mode="mean")[0]
    )
    assert not torch.equal(model.predict(obs, act)[0], model.predict(obs, act)[0])
    with pytest.raises(ValueError, match="fixed_member"):
        model.predict(obs, act, mode="fixed_member")


def test_dynamics_module_declares_and_writes_its_keys() -> None:
    model, _ = fit(linear(500), epochs=2)
    module = DynamicsModule(model, mode="mean")
    assert module.in_keys == [keys.OBSERVATION, keys.ACTION]
    td = module(
        TensorDict(
            {keys.OBSERVATION: torch.zeros(2, 3, 2), keys.ACTION: torch.zeros(2, 3, 1)}, [2, 3]
        )
    )
    assert td[keys.NEXT, keys.OBSERVATION].shape == (2, 3, 2)
    with pytest.raises(ValueError, match="DynamicsModule"):
        module(
            TensorDict({keys.OBSERVATION: torch.zeros(4, 5), keys.ACTION: torch.zeros(4, 1)}, [4])
        )


def test_model_env_passes_specs_and_torchrl_cem_plans_on_it() -> None:
    # x' = x + a, reward = -x'^2: from x = 1 the best first action is a = -1.
    g = gen(0)
    obs = torch.rand(4000, 1, generator=g) * 4 - 2
    act = torch.rand(4000, 1, generator=g) * 2 - 1
    model, _ = fit(batch(obs, act, obs + act, -((obs + act) ** 2)), epochs=80)
    for mode in ("random_member", "fixed_member", "mean"):
        check_env_specs(ModelEnv(model, -torch.ones(1), torch.ones(1), start_states=obs, mode=mode))
    env = ModelEnv(model, -torch.ones(1), torch.ones(1), mode="mean")
    torch.manual_seed(0)
    planner = CEMPlanner(env, planning_horizon=3, optim_steps=5, num_candidates=100, top_k=10)
    td = planner(TensorDict({keys.OBSERVATION: torch.ones(1)}, []))
    assert td[keys.ACTION].item() < -0.7


def test_trainer_rejects_bad_data_with_clear_errors() -> None:
    data = linear(100)
    model = GaussianEnsemble(2, 1, members=2, elites=1, hidden_size=8)
    trainer = EnsembleTrainer(model, max_epochs=1)
    with pytest.raises(ValueError, match="weights"):
        trainer.fit(data, -torch.ones(100))
    bad = data.clone()
    bad[keys.OBSERVATION][0, 0] = float("nan")
    with pytest.raises(ValueError, match="non-finite values in observation"):
        trainer.fit(bad)
    with pytest.raises(KeyError, match="lacks"):
        trainer.fit(data.exclude(keys.ACTION))


def test_error_by_source_finds_bias_and_plots(tmp_path) -> None:
    model, _ = fit(linear(2000), epochs=40)
    on = linear(500, seed=3)
    shifted = linear(500, a=A * 1.3, seed=4)  # transitions the model has not seen
    out = model_error_by_source(model, {"policy": on, "random": shifted})
    assert out["random"]["rmse"][:2].mean() > 5 * out["policy"]["rmse"][:2].mean()
    path = plot_model_error(out, tmp_path / "fig8.png")
    assert path.stat().st_size > 1000


def test_trainer_fits_from_a_torchrl_replay_buffer() -> None:
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    d_real = TensorDictReplayBuffer(storage=LazyTensorStorage(5000))
    d_real.extend(linear(2000))
    model, _ = fit(linear(10), epochs=1)  # a model to refit
    result = EnsembleTrainer(model, max_epochs=30).fit(d_real, generator=gen())
    test = linear(500, seed=7)
    nxt, _ = model.predict(test[keys.OBSERVATION], test[keys.ACTION], mode="mean")
    assert (nxt - test[keys.NEXT, keys.OBSERVATION]).pow(2).mean().sqrt() < 0.05
    assert result.epochs >= 1


def test_holdout_rows_are_fixed_and_never_trained_on() -> None:
    """Corrupt exactly the held-out rows: a fit must not learn them, at any buffer size."""
    trainer = EnsembleTrainer(GaussianEnsemble(2, 1, members=2, elites=1))
    mask = trainer.holdout_mask(3000)
    assert torch.equal(mask[:1000], trainer.holdout_mask(1000))  # a row keeps its split
    assert 0.17 < mask.float().mean() < 0.23  # holdout_ratio 0.2
    assert not torch.equal(mask, EnsembleTrainer(trainer.model, split_seed=1).holdout_mask(3000))
    data = linear(3000)
    data[keys.NEXT, keys.OBSERVATION][mask] += 5.0  # held-out rows lie
    clean = linear(3000)
    bias = {}
    for split in ("fixed", "redrawn"):  # patience off: the lying holdout never improves
        model, result = fit(data, epochs=40, patience=40, split=split)
        pred, _ = model.predict(clean[keys.OBSERVATION], clean[keys.ACTION], mode="mean")
        bias[split] = float((pred - clean[keys.NEXT, keys.OBSERVATION]).mean())
        if split == "fixed":
            assert min(result.holdout_mse) > 10  # scored on the lying rows only
    # lies of +5 on one row in five: a fit that trains on them predicts about +1 too high
    assert abs(bias["fixed"]) < 0.1, bias  # trained on the true rows only
    assert bias["redrawn"] > 0.5, bias  # a redrawn split trains on the lies


def test_refits_are_bounded_in_gradient_steps_and_the_count_is_checkpointed() -> None:
    torch.manual_seed(0)
    model = GaussianEnsemble(2, 1, members=3, elites=2, hidden_size=32)
    trainer = EnsembleTrainer(model, max_epochs=30, patience=30, refit_steps=7, batch_size=64)
    first = trainer.fit(linear(2000), generator=gen())
    assert first.grad_steps == 30 * 25  # the first fit is not capped (1600 rows / 64)
    second = trainer.fit(linear(2250), generator=gen())
    assert second.grad_steps == 7 and second.epochs == 1
    clone = EnsembleTrainer(model, refit_steps=7)
    clone.load_state_dict(trainer.state_dict())
    assert clone.fits == 2
    uncapped = EnsembleTrainer(model, max_epochs=2, refit_steps=None, batch_size=64)
    uncapped.load_state_dict(trainer.state_dict())
    assert uncapped.fit(linear(2250), generator=gen()).grad_steps == 2 * 29
    with pytest.raises(ValueError, match="split must be"):
        EnsembleTrainer(model, split="sometimes")  # type: ignore[arg-type]
