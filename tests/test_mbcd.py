"""MBCD's detector, the learned-detector issue's baseline: its formula, gates, a real shift."""

import math
from pathlib import Path

import numpy as np
import pytest
import torch

from fastslow.models import GaussianEnsemble
from fastslow.switching import MBCDDetector, mbcd_evidence


def _mbcd_reference(means: np.ndarray, variances: np.ndarray, x: np.ndarray, num_stds: float):
    """MBCD's own numpy code (``get_logprob2`` and the new-model pdf), one transition.

    ``means``/``variances``: ``[members, dim]`` in env units; ``x``: ``[dim]``.
    """
    k = x.shape[-1]
    mean = np.mean(means, axis=0)
    variance = (np.mean(means**2 + variances, axis=0) - mean**2) + 1e-6
    log_prob = (
        -1
        / 2
        * (
            k * np.log(2 * np.pi)
            + np.log(variance).sum(-1)
            + (np.power(x - mean, 2) / variance).sum(-1)
        )
    )
    log_prob = np.log(np.exp(log_prob) + 1e-8)
    var_mean = np.linalg.norm(np.std(means, axis=0), axis=-1)
    new = (
        -1
        / 2
        * (
            k * np.log(2 * np.pi)
            + np.log(variance).sum(-1)
            + (np.power(x - (x + num_stds * np.sqrt(variance)), 2) / variance).sum(-1)
        )
    )
    new = np.log(np.exp(new) + 1e-8)
    return new - log_prob, var_mean


@pytest.mark.parametrize("scale", [0.05, 1.0, 30.0])  # near, moderate, far (floored) residuals
def test_evidence_equals_mbcds_own_formula(scale: float) -> None:
    torch.manual_seed(0)
    model = GaussianEnsemble(3, 2, members=5, elites=2, hidden_size=16)
    model.out_std.fill_(0.3)  # a non-trivial output scale, as after a fit
    obs, act = torch.randn(6, 3), torch.randn(6, 2)
    next_obs, rew = obs + scale * torch.randn(6, 3), scale * torch.randn(6, 1)
    llr, dis = mbcd_evidence(model, obs, act, next_obs, rew, num_stds=2.0)
    with torch.no_grad():
        x = model.normalize_inputs(obs, act)
        mean, logvar = model(x.expand(5, *x.shape))
        mean = (mean.double() * model.out_std.double() + model.out_mean.double()).numpy()
        var = (torch.exp(logvar.double()) * model.out_std.double() ** 2).numpy()
    real = torch.cat([next_obs - obs, rew], -1).double().numpy()
    for i in range(6):
        ref_llr, ref_dis = _mbcd_reference(mean[:, i], var[:, i], real[i], 2.0)
        assert float(llr[i]) == pytest.approx(ref_llr, rel=1e-5, abs=1e-4)
        assert float(dis[i]) == pytest.approx(ref_dis, rel=1e-5)


def test_evidence_is_half_the_excess_of_squared_z_where_not_floored() -> None:
    torch.manual_seed(1)
    model = GaussianEnsemble(2, 1, members=3, elites=2, hidden_size=8)
    obs, act = torch.zeros(1, 2), torch.zeros(1, 1)
    pred, rew = model.predict(obs, act, mode="mean")
    # at the predictive mean, z = 0: llr = -k * num_stds^2 / 2 unless the density is floored
    llr, _ = mbcd_evidence(model, obs, act, pred, rew, num_stds=1.0)
    assert float(llr[0]) <= 0.0
    assert float(llr[0]) >= -3 * 1.0 / 2 - 1e-4


def test_gates_and_threshold() -> None:
    det = MBCDDetector(threshold=10.0, max_std=0.5, min_steps=3)
    # the first min_steps transitions of a context add nothing, however surprising
    assert not any(det.update(100.0, 0.0) for _ in range(4))
    assert det.statistic == 0.0
    # a novel state (members disagree) is no evidence
    assert not det.update(100.0, 0.6) and det.statistic == 0.0
    # negative evidence keeps the statistic at zero; positive evidence accumulates
    assert not det.update(-5.0, 0.1) and det.statistic == 0.0
    assert not det.update(6.0, 0.1) and det.statistic == 6.0
    assert det.update(6.0, 0.1)  # 12 > 10: a change
    assert det.alarms == [8] and det.statistic == 0.0 and det.context_steps == 0
    assert not det.update(100.0, 0.0)  # a new context: min_steps again


def test_state_survives_a_checkpoint() -> None:
    det = MBCDDetector(threshold=50.0, min_steps=1)
    for llr in (0.0, 0.0, 7.0, 8.0):
        det.update(llr, 0.0)
    again = MBCDDetector(threshold=50.0, min_steps=1)
    again.load_state_dict(det.state_dict())
    assert (again.statistic, again.context_steps, again.seen) == (15.0, 4, 4)
    assert again.update(40.0, 0.0) == det.update(40.0, 0.0) is True


@pytest.mark.parametrize("seed", [0, 2])
def test_flags_a_real_gravity_shift_on_a_fixed_policy_and_is_quiet_before(seed: int) -> None:
    """The point mass, a model fitted to 1,000 random transitions at g = 9.81, then 5,000
    random steps with gravity 3 from step 4,000. Measured (seeds 0-3, g = 3, 15, 3, 15):
    flagged 309, 856 and 167 steps after the change, missed once in 1,000 steps; the
    statistic's largest value before the change 16-33 against the threshold of 100."""
    from test_detector import point_mass_shift_rollout

    td = point_mass_shift_rollout(lambda m: MBCDDetector(m, min_steps=500), seed, 3.0)
    flags = (td["next", "change"].reshape(-1).nonzero().flatten() + 1).tolist()
    assert flags, "the shift was never flagged"
    assert flags[0] > 4000, f"false alarm at step {flags[0]} (stationary until 4000)"
    assert flags[0] <= 4400, f"flagged only at step {flags[0]}"
    score = td["next", "change_score"].reshape(-1)
    assert math.isfinite(float(score.max()))


def _agent_alarms(root: str, tmp_path: Path, seed: int, shifts: str) -> list[int]:
    from test_fast_slow import LEARNED

    from fastslow.config import load_config
    from fastslow.experiments import read_metrics, run_experiment

    drop = ("switching.detector", "model.holdout_split", "model.refit_steps", "env.shifts")
    drop += ("agent.total_steps",)
    cfg = load_config(
        f"{root}/recipes/quickstart_scratch.yaml",
        [
            *[o for o in LEARNED if not o.startswith(drop)],
            f"env.shifts={shifts}",
            "agent.total_steps=1200",
            "switching.detector=mbcd",
            "switching.mbcd.min_steps=300",
            f"run.seed={seed}",
            "run.threads=1",
            f"logging.root_dir={tmp_path}",
        ],
    )
    rows = read_metrics(run_experiment(cfg, recipe="q.yaml").run_dir.path)
    return [r["switch/change_detected_at"] for r in rows if "switch/change_detected_at" in r]


@pytest.mark.parametrize("seed", [0, 1])
def test_switches_a_learning_agent_on_the_shift(root: str, tmp_path: Path, seed: int) -> None:
    """The fast-slow agent while SAC learns (the point mass, gravity 3 from step 900).

    Measured: flagged at 905 and 959 (seeds 0, 1); seed 3 missed it within 300 steps.
    """
    alarms = _agent_alarms(root, tmp_path, seed, "[{at_step: 900, gravity: 3.0}]")
    assert len(alarms) == 1 and 900 < alarms[0] <= 1000, alarms


def test_no_alarm_on_a_learning_agent_without_a_change(root: str, tmp_path: Path) -> None:
    """Seed 3: the surprise detector's false alarm at 1,100 (fixed holdout) is the
    learned-detector issue's regression case; MBCD's novelty gate stays quiet."""
    assert _agent_alarms(root, tmp_path, 3, "[]") == []


@pytest.mark.parametrize("kind", ["mbcd", "episode"])
def test_an_armed_detectors_state_loads_into_an_unarmed_one(kind: str) -> None:
    """A resumed run loads the env's state before it arms the detector with the model:
    the model (the learner's, checkpointed there) must not be part of the env's state."""
    from torchrl.envs import Compose

    from fastslow.switching import EpisodeErrorDetector

    cls = MBCDDetector if kind == "mbcd" else EpisodeErrorDetector
    model = GaussianEnsemble(2, 1, members=3, elites=2, hidden_size=8)
    armed = cls()
    armed.model = model
    assert armed.model is model and list(armed.children()) == []
    state = Compose(armed).state_dict()
    assert not any("model" in k for k in state), list(state)
    fresh = Compose(cls())
    fresh.load_state_dict(state)  # raised "Unexpected key(s) transforms.0.model..." before
    assert fresh[0].model is None


def test_the_context_counts_every_step_and_continues_a_pretraining() -> None:
    """MBCD counts a context's steps from the env's first (before any model exists); a
    run started from another run's checkpoint continues that run's context."""
    from torchrl.envs import GymEnv, TransformedEnv

    env = TransformedEnv(GymEnv("Pendulum-v1"), MBCDDetector(min_steps=5))
    env.rollout(7)
    assert env.transform.context_steps == 7 and env.transform.statistic == 0.0
    det = MBCDDetector(min_steps=5000)
    det.continue_context(30_000)
    assert det.update(200.0, 0.0)  # past min_steps at once: the evidence counts
