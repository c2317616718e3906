"""The fast-slow agent switches to slow after a change and back, and the logs show it."""

from pathlib import Path

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from test_sac import POINT_MASS_NETS
from torchrl.collectors import Collector
from torchrl.envs import Compose, GymEnv, InitTracker, TransformedEnv

from fastslow import keys
from fastslow.config import load_config
from fastslow.envs import DynamicsShift, Shift
from fastslow.experiments import read_metrics, run_experiment
from fastslow.switching import (
    FastSlowPolicy,
    OracleDetector,
    SlowPhase,
    SwitchBack,
    should_switch_back,
)

CHEAP = [
    "env.name=Pendulum-v1",
    "env.max_episode_steps=200",
    "env.shifts=[{at_step: 800, gravity: 14.0}]",
    "agent.total_steps=1600",
    "agent.eval_every=400",
    "agent.eval_episodes=1",
    "agent.random_steps=400",
    "model.max_epochs=5",
    "model.hidden_size=32",
    "model.ensemble_size=3",
    "model.num_elites=2",
    "sac.hidden_size=32",
    "sac.updates_per_step=1",
    "sac.rollout_length=3",
    "sac.rollouts_initial=300",
    "sac.rollouts_per_epoch=150",
    "planner.population=16",
    "planner.elites=4",
    "planner.iterations=2",
    "planner.horizon=4",
    "switching.planner_steps=600",
    "switching.sac_burn_in=400",
]


def test_switches_to_slow_after_the_change_and_back(root: str, tmp_path: Path) -> None:
    cfg = load_config(
        f"{root}/recipes/quickstart_scratch.yaml",
        [*CHEAP, f"logging.root_dir={tmp_path}", "logging.progress=false"],
    )
    result = run_experiment(cfg, recipe="quickstart_scratch.yaml")
    rows = read_metrics(result.run_dir.path)
    batches = [r for r in rows if "agent/mode" in r]
    modes = [(r["step"], r["agent/mode"]) for r in batches]
    # batches end at 200, 400, ...; the change at 800 is seen in the batch ending at 800
    assert modes == [
        (200, "random"),
        (400, "random"),
        (600, "fast"),
        (800, "fast"),
        (1000, "slow"),
        (1200, "slow"),
        (1400, "slow"),
        (1600, "fast"),
    ]
    assert [r["switch/change_detected_at"] for r in rows if "switch/change_detected_at" in r] == [
        800
    ]
    assert [r["switch/back_to_fast_at"] for r in rows if "switch/back_to_fast_at" in r] == [1400]
    # the weighting of new samples reaches the model trainer: none before the change,
    # every sample collected since the change after it
    up = {
        r["step"]: r["model/upweighted_samples"] for r in batches if "model/upweighted_samples" in r
    }
    assert up[600] == 0 and up[800] == 0
    assert up[1000] == 200 and up[1200] == 400 and up[1600] == 800
    # SAC training pauses after the change and resumes after the burn-in (400 steps)
    sac_rows = [r["step"] for r in batches if "sac/loss_qvalue" in r]
    assert sac_rows == [400, 600, 800, 1200, 1400, 1600]
    evals = [r for r in rows if "eval/mode" in r]
    assert {r["eval/mode"] for r in evals if 800 < r["step"] <= 1400} == {"slow"}
    assert (result.run_dir.path / "curve.png").stat().st_size > 5000


def test_oracle_detector_and_policy_compose_in_a_collector() -> None:
    env = TransformedEnv(
        GymEnv("Pendulum-v1"),
        Compose(InitTracker(), DynamicsShift([Shift(30, {"gravity": 4.0})]), OracleDetector()),
    )
    fast = TensorDictModule(lambda o: o[..., :1] * 0, [keys.OBSERVATION], [keys.ACTION])
    slow = TensorDictModule(lambda o: o[..., :1] * 0 + 0.5, [keys.OBSERVATION], [keys.ACTION])
    policy = FastSlowPolicy(fast, slow)
    collector = Collector(env, policy, frames_per_batch=20, total_frames=60)
    batches = []
    for batch in collector:
        batches.append(batch)
        if batch[keys.NEXT, keys.CHANGE].any():
            policy.mode = "slow"
    collector.shutdown()
    flags = torch.cat([b[keys.NEXT, keys.CHANGE] for b in batches]).flatten()
    assert flags.nonzero().flatten().tolist() == [29]  # transition 29 leads into step 30
    assert batches[2][keys.MODE].unique().tolist() == [1]  # slow acted after the switch
    assert torch.all(batches[2][keys.ACTION] == 0.5)
    assert batches[0][keys.MODE].unique().tolist() == [0]


def test_switch_back_criteria_combine() -> None:
    phase = SlowPhase(change_step=0, step=600, pre_change_return=-100.0, planner_return=-105.0)
    assert should_switch_back(phase, ["return"], return_fraction=0.9)  # -105 >= -110
    assert not should_switch_back(phase, ["return"], return_fraction=0.99)
    assert not should_switch_back(phase, ["budget"], planner_steps=1000)
    assert should_switch_back(phase, ["budget", "return"], planner_steps=1000)
    assert not should_switch_back(phase, ["budget", "return"], combine="all", planner_steps=1000)
    assert not should_switch_back(SlowPhase(0, 10), ["return"])  # no evals yet


def test_policy_rejects_unknown_mode() -> None:
    fast = TensorDictModule(lambda o: o, [keys.OBSERVATION], [keys.ACTION])
    policy = FastSlowPolicy(fast, fast)
    try:
        policy.mode = "medium"
    except ValueError as exc:
        assert "fast" in str(exc)
    else:
        raise AssertionError("expected ValueError")
    assert policy(TensorDict({keys.OBSERVATION: torch.zeros(2)}, []))[keys.MODE].item() == 0


def test_model_error_criterion(root: str, tmp_path: Path) -> None:
    phase = SlowPhase(0, 500, pre_change_error=0.1, model_error=0.11)
    assert should_switch_back(phase, ["model_error"], error_tolerance=0.2)
    assert not should_switch_back(phase, ["model_error"], error_tolerance=0.05)
    assert not should_switch_back(SlowPhase(0, 500, model_error=0.1), ["model_error"])
    # in the agent: the model's error on each new episode is logged, and a huge
    # tolerance switches back after the first slow episode
    cfg = load_config(
        f"{root}/recipes/quickstart_scratch.yaml",
        [
            *CHEAP,
            "switching.switch_back=[model_error]",
            "switching.error_tolerance=1000",
            "agent.total_steps=1200",
            f"logging.root_dir={tmp_path}",
            "logging.progress=false",
        ],
    )
    rows = read_metrics(run_experiment(cfg, recipe="q.yaml").run_dir.path)
    assert [r["switch/back_to_fast_at"] for r in rows if "switch/back_to_fast_at" in r] == [1000]
    assert all(r["model/episode_error"] > 0 for r in rows if "model/episode_error" in r)


LEARNED = [
    "env.name=fastslow/PointMass-v0",
    "env.max_episode_steps=50",
    "env.shifts=[{at_step: 1500, gravity: 3.0}]",
    "agent.total_steps=2200",
    "agent.eval_episodes=2",
    "agent.eval_every=500",
    "agent.random_steps=200",
    *POINT_MASS_NETS,
    "sac.updates_per_step=1",
    "sac.rollout_length=1",
    "sac.rollouts_initial=500",
    "sac.rollouts_per_epoch=250",
    "planner.population=32",
    "planner.elites=4",
    "planner.iterations=2",
    "planner.horizon=8",
    "switching.detector=learned",
    "switching.calibration_episodes=10",
    # Measured 2026-12-15: with the default fixed holdout split this seed raises a false
    # alarm at 1,100 (the surprise statistic moves with the fits' early stops); the
    # per-episode detector is calibrated on redrawn splits. A regression case for the
    # learned-detector issue; see docs/fast_slow.md.
    "model.holdout_split=redrawn",
    "model.refit_steps=null",
    "switching.planner_steps=300",
    "switching.sac_burn_in=100",
    "checkpoint.every=0",
    "logging.progress=false",
]


def test_learned_detector_switches_the_agent_on_a_real_shift(root: str, tmp_path: Path) -> None:
    """No oracle: the agent finds the gravity change at 1,500 from its model's surprise.

    Measured: detected at 1,650 / 1,600 / 1,550 (seeds 0-2, no alarm before the change);
    with no change at all, seed 3 raised one false alarm at 1,100 (docs/fast_slow.md).
    """
    cfg = load_config(
        f"{root}/recipes/quickstart_scratch.yaml", [*LEARNED, f"logging.root_dir={tmp_path}"]
    )
    rows = read_metrics(run_experiment(cfg, recipe="q.yaml").run_dir.path)
    detected = [r["switch/change_detected_at"] for r in rows if "switch/change_detected_at" in r]
    slow = [r["step"] for r in rows if r.get("agent/mode") == "slow"]
    assert len(detected) == 1 and 1500 < detected[0] <= 1800, detected
    assert slow and min(slow) > detected[0]  # slow only after the detection
    assert any(r.get("agent/mode") == "fast" and r["step"] > max(slow) for r in rows)


def test_switch_back_rule_refuses_unknown_criteria_and_combine_when_made() -> None:
    with pytest.raises(ValueError, match="criteria must be one or more of"):
        SwitchBack(["budgte"])
    with pytest.raises(ValueError, match="criteria must be one or more of"):
        SwitchBack([])
    with pytest.raises(ValueError, match="combine must be 'any' or 'all', got 'al'"):
        SwitchBack(["budget", "return"], combine="al")
    assert SwitchBack(["budget", "model_error"], combine="all").combine == "all"
