"""The learned detector's mechanics: calibrated threshold, quiet when stationary, fast on a shift.

On HalfCheetah with a model fitted to 5,000 random transitions the surprise signal of a
gravity shift is weak (+0.25 calibration std); that end-to-end case is not yet reliable
(see docs/fast_slow.md), so these tests pin the detector on synthetic surprise streams.
"""

from typing import Any

import pytest
import torch

from fastslow.models import GaussianEnsemble
from fastslow.switching.learned import ModelErrorDetector, surprise


def stream(n: int, shift: float, seed: int, rho: float = 0.0) -> list[float]:
    g = torch.Generator().manual_seed(seed)
    e = torch.randn(n, generator=g)
    z = torch.zeros(n)
    for t in range(n):  # AR(1): surprise is autocorrelated within an episode
        z[t] = (rho * z[t - 1] if t else 0.0) + e[t]
    return (z + shift).tolist()


@pytest.mark.parametrize("rho", [0.0, 0.5])
def test_quiet_on_stationary_surprise_and_fast_on_a_shift(rho: float) -> None:
    det = ModelErrorDetector(calibration_steps=2000)
    assert not any(det.update(z) for z in stream(2000, 0.0, seed=1, rho=rho))
    assert det.calibrated and det.threshold >= det.min_threshold
    assert not any(det.update(z) for z in stream(5000, 0.0, seed=2, rho=rho))
    flags = [det.update(z) for z in stream(1000, 1.0, seed=3, rho=rho)]
    assert any(flags)
    assert flags.index(True) < 150, flags.index(True)
    assert not det.calibrated  # it recalibrates after an alarm


def test_never_alarms_while_calibrating_or_without_a_model() -> None:
    det = ModelErrorDetector(calibration_steps=100)
    assert not any(det.update(50.0) for _ in range(100))
    assert det.model is None


def test_surprise_grows_with_the_prediction_error() -> None:
    model = GaussianEnsemble(2, 1, members=2, elites=2, hidden_size=8)
    obs, act = torch.zeros(4, 2), torch.zeros(4, 1)
    pred, rew = model.predict(obs, act, mode="mean")
    near = surprise(model, obs, act, pred, rew)
    far = surprise(model, obs, act, pred + 10.0, rew)
    assert (far > near + 3).all()


@pytest.mark.parametrize("seed, gravity", [(0, 3.0), (1, 15.0), (2, 3.0)])
def test_episode_detector_flags_a_real_gravity_shift_and_stays_quiet_before(
    seed: int, gravity: float
) -> None:
    """On the point mass: a model fitted to 1,000 random transitions at g = 9.81, then
    5,000 random steps through the detector with gravity changed at step 4,000: 30
    calibration episodes (1,500 steps), 2,500 stationary steps with no alarm, and the
    change flagged within 300 steps (measured over 12 seeds: 100-250)."""
    from fastslow.switching import EpisodeErrorDetector

    td = point_mass_shift_rollout(EpisodeErrorDetector, seed, gravity)
    flags = td["next", "change"].reshape(-1).nonzero().flatten().tolist()
    assert flags, "the shift was never flagged"
    first = flags[0] + 1  # real steps taken when the flag was raised
    assert first > 4000, f"false alarm at step {first} (stationary until 4000)"
    assert first <= 4300, f"flagged only at step {first}"


def point_mass_shift_rollout(make_detector: Any, seed: int, gravity: float) -> Any:
    """A model fitted to 1,000 random point-mass transitions at g = 9.81, then 5,000
    random steps through ``make_detector(model)`` with gravity ``gravity`` from step 4,000.
    """
    from torchrl.envs.utils import RandomPolicy

    from fastslow.config import EnvConfig, ShiftConfig
    from fastslow.envs import make_env
    from fastslow.models import EnsembleTrainer
    from fastslow.seeding import seed_everything

    seed_everything(seed)
    base = EnvConfig(name="fastslow/PointMass-v0", max_episode_steps=50)
    train_env = make_env(base, seed=seed)
    data = train_env.rollout(1000, RandomPolicy(train_env.action_spec), break_when_any_done=False)
    model = GaussianEnsemble(2, 1, members=5, elites=3, hidden_size=64)
    EnsembleTrainer(model, max_epochs=50).fit(data, generator=torch.Generator().manual_seed(seed))
    shifted = EnvConfig(
        name=base.name, max_episode_steps=50, shifts=[ShiftConfig(at_step=4000, gravity=gravity)]
    )
    env = make_env(shifted, seed=seed + 100)
    env.append_transform(make_detector(model))
    return env.rollout(5000, RandomPolicy(env.action_spec), break_when_any_done=False)


def test_a_primed_oracle_flags_only_the_scheduled_change() -> None:
    """run.init_from at step 3 (gravity 9.81 since step 1), a change at 8: one flag, at 8.

    (A regression: primed values are Python floats, the env reports float32, and the
    oracle read 9.81 vs float32(9.81) as a change on the first step after init_from.)
    """
    from torchrl.envs import Compose, GymEnv, TransformedEnv

    from fastslow.envs import DynamicsShift, Shift
    from fastslow.switching import OracleDetector

    env = TransformedEnv(
        GymEnv("Pendulum-v1"),
        Compose(
            DynamicsShift([Shift(1, {"gravity": 9.81}), Shift(8, {"gravity": 5.0})]),
            OracleDetector(),
        ),
    )
    shift, oracle = env.transform[0], env.transform[1]
    shift.set_global_step(3)
    oracle.prime(shift.scheduled_values(2))
    flags = env.rollout(10)["next", "change"].reshape(-1).tolist()
    assert flags == [False] * 4 + [True] + [False] * 5  # steps 4..13: the change at 8


def _detectors() -> dict[str, Any]:
    from fastslow.switching import (
        BiasDetector,
        OracleDetector,
        PersistenceDetector,
        RescoredDetector,
    )
    from fastslow.switching.learned import EpisodeErrorDetector
    from fastslow.switching.mbcd import MBCDDetector

    torch.manual_seed(0)
    model = GaussianEnsemble(2, 1, members=3, elites=2, hidden_size=8)
    return {
        "oracle": OracleDetector,
        "model_error": lambda: ModelErrorDetector(model, calibration_steps=10, min_threshold=1),
        "episode_error": lambda: EpisodeErrorDetector(
            model, calibration_episodes=2, min_threshold=0.5, drift=-1.0
        ),
        "mbcd": lambda: MBCDDetector(model, threshold=-1.0, min_steps=5, max_std=10.0),
        "bias": lambda: BiasDetector(
            model,
            calibration_episodes=2,
            lag=0,
            min_share=0.0,
            gate=1e9,
            drift=-1.0,
            min_threshold=0.5,
        ),
        "persistent": lambda: PersistenceDetector(
            model, calibration_episodes=2, lag=0, min_share=0.0, gate=1e9, threshold=0.01
        ),
        "rescored": lambda: RescoredDetector(
            model,
            calibration_episodes=2,
            min_reference=2,
            min_share=0.0,
            gate=1e9,
            threshold=0.01,
            calibration_decisions=0,
        ),
    }


def _same(a: Any, b: Any) -> bool:
    """Equal nested state, tensors compared by value."""
    if isinstance(a, torch.Tensor):
        return isinstance(b, torch.Tensor) and torch.equal(a, b)
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return a == b


@pytest.mark.parametrize(
    "kind", ["oracle", "model_error", "episode_error", "mbcd", "bias", "persistent", "rescored"]
)
def test_a_detector_on_a_batched_env_keeps_each_envs_state(kind: str) -> None:
    """Appended to a TorchRL SerialEnv of 2, a detector flags and scores each env as a
    detector watching that env alone does (same seeds), and checkpoints both states."""
    from tensordict.nn import TensorDictModule
    from torchrl.envs import SerialEnv, TransformedEnv

    from fastslow import keys
    from fastslow.config import EnvConfig, ShiftConfig
    from fastslow.envs import make_env

    cfgs = [  # the envs differ: episode ends (partial resets) and the change's step
        EnvConfig(
            name="fastslow/PointMass-v0",
            max_episode_steps=20,
            shifts=[ShiftConfig(at_step=30, gravity=3.0)],
        ),
        EnvConfig(
            name="fastslow/PointMass-v0",
            max_episode_steps=15,
            shifts=[ShiftConfig(at_step=50, gravity=15.0)],
        ),
    ]
    make = _detectors()[kind]
    policy = TensorDictModule(
        lambda o: (0.3 - o[..., :1]).clamp(-1, 1), [keys.OBSERVATION], [keys.ACTION]
    )
    batched = TransformedEnv(SerialEnv(2, [lambda c=c: make_env(c) for c in cfgs]), make())
    batched.set_seed(0)
    out = batched.rollout(80, policy, break_when_any_done=False)
    seed, alone = 0, []
    for cfg in cfgs:  # SerialEnv seeds env i+1 with what env i's set_seed returned
        env = TransformedEnv(make_env(cfg), make())
        first, seed = seed, env.set_seed(seed)
        alone.append(env.rollout(80, policy, break_when_any_done=False))
        assert first is not None
    flags = out[keys.NEXT, keys.CHANGE]
    for i in range(2):
        assert torch.equal(out[i][keys.OBSERVATION], alone[i][keys.OBSERVATION])
        assert torch.equal(flags[i], alone[i][keys.NEXT, keys.CHANGE]), i
        assert torch.allclose(
            out[i][keys.NEXT, keys.CHANGE_SCORE], alone[i][keys.NEXT, keys.CHANGE_SCORE]
        )
    assert flags.any(), "no env raised a change: the test would not tell envs apart"
    state = batched.transform.state_dict()
    again = make()
    again.load_state_dict(state)
    assert _same(again.get_extra_state(), batched.transform.get_extra_state())
    assert len(again.get_extra_state()["last" if kind == "oracle" else "envs"]) == 2
    with pytest.raises(ValueError, match="state of 2 env"):
        TransformedEnv(make_env(cfgs[0]), again).rollout(3, policy)
