"""The real env: TorchRL specs, the standard transforms, and dynamics shifts that are real."""

import numpy as np
import pytest
import torch
from torchrl.envs import GymEnv, TransformedEnv
from torchrl.envs.utils import check_env_specs

from fastslow import keys
from fastslow.config import EnvConfig, ShiftConfig
from fastslow.envs import DynamicsShift, Shift, make_env


def zero_action_rollout(env, steps: int):
    action = torch.zeros(env.action_spec.shape)
    td = env.reset()
    out = []
    for _ in range(steps):
        td["action"] = action
        td = env.step(td)
        out.append(td["next", "observation"].clone())
        td = td["next"]
    return torch.stack(out)


@pytest.mark.parametrize("shifts", [[], [ShiftConfig(at_step=2, gravity=15.0)]])
def test_make_env_passes_check_env_specs(shifts) -> None:
    env = make_env(EnvConfig(shifts=shifts), seed=0)
    check_env_specs(env)
    td = env.rollout(300)
    assert td.shape == (250,), "StepCounter(250) truncates the paper's episode"
    assert td["next", keys.TRUNCATED][-1].item()
    assert td["next", keys.OBSERVATION].dtype == torch.float32
    assert td[keys.IS_INIT][0].item() and not td[keys.IS_INIT][1:].any()
    assert torch.allclose(td["next", keys.EPISODE_RETURN][-1], td["next", keys.REWARD].sum())


def test_higher_gravity_makes_the_torso_fall_faster() -> None:
    # rootz is observation 0 of HalfCheetah; under zero action the body drops onto its legs.
    depth = {}
    for g in (3.0, 9.81, 20.0):
        env = make_env(EnvConfig(shifts=[ShiftConfig(at_step=0, gravity=g)]), seed=0)
        obs = zero_action_rollout(env, 2)
        depth[g] = -float(obs[-1, 0])
    assert depth[3.0] < depth[9.81] < depth[20.0]
    assert depth[20.0] - depth[9.81] > 0.02  # measured: 0.105 vs 0.071 m after 0.1 s
    assert depth[9.81] - depth[3.0] > 0.01


def test_shift_takes_effect_at_the_scheduled_global_step_across_resets() -> None:
    env = make_env(
        EnvConfig(max_episode_steps=4, shifts=[ShiftConfig(at_step=6, gravity=2.0)]), seed=0
    )
    model = env.base_env._env.unwrapped.model
    td = env.rollout(10, break_when_any_done=False)  # resets after steps 4 and 8
    g = td[keys.dynamics("gravity")].squeeze(-1)
    assert g[:6].tolist() == pytest.approx([9.81] * 6)  # transitions 0..5 under 9.81
    assert g[6:].tolist() == pytest.approx([2.0] * 4)  # transition 6 on under 2.0
    assert model.opt.gravity[2] == pytest.approx(-2.0)
    assert env.transform[-1].global_step == 10


def test_mass_and_friction_scale_the_nominal_model() -> None:
    env = make_env(
        EnvConfig(shifts=[ShiftConfig(at_step=1, body_mass_scale=2.0, friction_scale=0.5)]), seed=0
    )
    model = env.base_env._env.unwrapped.model
    mass0, fric0 = model.body_mass.copy(), model.geom_friction[:, 0].copy()
    inertia0 = model.body_inertia.copy()
    env.rollout(2)
    np.testing.assert_allclose(model.body_mass, 2 * mass0)
    np.testing.assert_allclose(model.body_inertia, 2 * inertia0)
    np.testing.assert_allclose(model.geom_friction[:, 0], 0.5 * fric0)
    assert env.transform[-1].values == {
        "gravity": pytest.approx(9.81),
        "body_mass_scale": 2.0,
        "friction_scale": 0.5,
    }


def test_mass_scale_changes_the_physics() -> None:
    heavy = make_env(EnvConfig(shifts=[ShiftConfig(at_step=0, body_mass_scale=3.0)]), seed=0)
    light = make_env(EnvConfig(), seed=0)
    a = zero_action_rollout(heavy, 5)
    b = zero_action_rollout(light, 5)
    assert (a - b).abs().max() > 1e-3


def test_eval_env_mirrors_training_values() -> None:
    cfg = EnvConfig(shifts=[ShiftConfig(at_step=1, gravity=4.0)])
    train, evaluation = make_env(cfg, seed=0), make_env(cfg, seed=1, schedule=False)
    train.rollout(3)
    evaluation.rollout(3)
    assert evaluation.transform[-1].values["gravity"] == pytest.approx(9.81)
    evaluation.transform[-1].set_values(train.transform[-1].values)
    assert evaluation.rollout(2)[keys.dynamics("gravity")].flatten().tolist() == [4.0, 4.0]


def test_state_dict_restores_step_and_physics() -> None:
    cfg = EnvConfig(shifts=[ShiftConfig(at_step=5, gravity=4.0)])
    env = make_env(cfg, seed=0)
    env.rollout(7)
    state = env.transform[-1].state_dict()
    fresh = make_env(cfg, seed=0)
    fresh.reset()
    fresh.transform[-1].load_state_dict(state)
    assert fresh.transform[-1].global_step == 7
    assert fresh.base_env._env.unwrapped.model.opt.gravity[2] == pytest.approx(-4.0)


@pytest.mark.parametrize("name", ["Hopper-v5", "InvertedPendulum-v5"])
def test_works_on_other_mujoco_envs(name: str) -> None:
    env = make_env(
        EnvConfig(name=name, shifts=[ShiftConfig(at_step=2, gravity=3.0, friction_scale=2.0)]),
        seed=0,
    )
    check_env_specs(env)
    model = env.base_env._env.unwrapped.model
    assert model.opt.gravity[2] == pytest.approx(-3.0)
    assert env.transform[-1].values["friction_scale"] == 2.0


def test_works_on_classic_control_gravity() -> None:
    env = TransformedEnv(GymEnv("Pendulum-v1"), DynamicsShift([Shift(2, {"gravity": 3.0})]))
    check_env_specs(env)  # takes steps: the shift has happened
    assert env.base_env._env.unwrapped.g == 3.0


def test_unsupported_parameter_and_env_give_clear_errors() -> None:
    with pytest.raises(ValueError, match="unknown parameter"):
        DynamicsShift([Shift(1, {"wind": 1.0})])
    env = TransformedEnv(GymEnv("Pendulum-v1"), DynamicsShift([Shift(1, {"body_mass_scale": 2.0})]))
    with pytest.raises(TypeError, match="not a MuJoCo env"):
        env.rollout(3)
    with pytest.raises(KeyError, match="untracked"):
        make_env(EnvConfig()).transform[-1].set_values({"friction_scale": 2.0})


def test_point_mass_is_a_known_linear_system_whose_gravity_shifts() -> None:
    from fastslow.envs import PointMassEnv

    env = PointMassEnv()
    env.reset(seed=0)
    env._state[:] = (0.0, 0.0)
    obs, *_ = env.step(np.zeros(1, dtype=np.float32))
    drift = -0.1 * 9.81 * np.sin(0.1)  # dt * g sin(slope)
    assert obs[1] == pytest.approx(drift, rel=1e-5) and obs[0] == pytest.approx(0.1 * drift)
    env._state[:] = (0.0, 0.0)
    obs, *_ = env.step(np.full(1, 9.81 * np.sin(0.1) / 2, dtype=np.float32))
    assert abs(obs[1]) < 1e-6  # the holding force cancels gravity

    cfg = EnvConfig(
        name="fastslow/PointMass-v0",
        max_episode_steps=50,
        shifts=[ShiftConfig(at_step=5, gravity=3.0)],
    )
    check_env_specs(make_env(cfg, seed=0))
    tenv = make_env(cfg, seed=0)
    td = tenv.rollout(10)
    assert td["dynamics", "gravity"].squeeze(-1).tolist()[3:6] == pytest.approx([9.81, 9.81, 3.0])
    assert tenv.transform[-1].simulator.gravity == 3.0
