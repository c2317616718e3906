"""Shared pretraining: runs that start from another run's checkpoint (run.init_from)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from test_sac import POINT_MASS_NETS

from fastslow.config import ConfigError, load_config
from fastslow.experiments import read_metrics, run_experiment
from fastslow.experiments.checkpoint import CheckpointStore

BASE = [
    "env.name=fastslow/PointMass-v0",
    "env.max_episode_steps=50",
    "env.shifts=[]",
    "agent.random_steps=200",
    "agent.eval_every=200",
    "agent.eval_episodes=2",
    *POINT_MASS_NETS,
    "sac.updates_per_step=1",
    "sac.rollout_length=1",
    "sac.rollouts_initial=300",
    "sac.rollouts_per_epoch=100",
    "planner.population=16",
    "planner.elites=4",
    "planner.iterations=2",
    "planner.horizon=5",
    "checkpoint.every=0",
    "logging.progress=false",
]
CHANGE = "env.shifts=[{at_step: 400, gravity: 3.0}]"


def _run(root: str, tmp: Path, name: str, *extra: str):
    cfg = load_config(
        f"{root}/recipes/quickstart_scratch.yaml",
        [*BASE, *extra, f"logging.root_dir={tmp}", f"logging.run_name={name}"],
    )
    return run_experiment(cfg, recipe=f"{name}.yaml")


@pytest.fixture(scope="module")
def pretrain(root: str, tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("pre")
    return _run(root, tmp, "pre", "agent.kind=sac", "agent.total_steps=400").run_dir.path


def _learner(run: Path) -> dict:
    return CheckpointStore(run / "checkpoints").load_latest()["parts"]["learner"]


@pytest.mark.parametrize(
    "agent",
    [
        ["agent.kind=sac", "sac.retrain_delay=100"],
        ["agent.kind=fast_slow", "switching.planner_steps=100", "switching.sac_burn_in=50"],
        ["agent.kind=planner", "planner.prior=zero"],
    ],
    ids=["sac", "fast_slow", "planner"],
)
def test_a_run_starts_where_the_pretraining_ended(
    agent: list[str], pretrain: Path, root: str, tmp_path: Path
) -> None:
    out = _run(
        root,
        tmp_path,
        "adapt",
        *agent,
        CHANGE,
        "agent.total_steps=600",
        f"run.init_from={pretrain}",
    ).run_dir.path
    pre_rows, rows = read_metrics(pretrain), read_metrics(out)
    # the pretraining curve is copied, then the run goes on from step 400
    assert rows[: len(pre_rows)] == pre_rows
    steps = [r["step"] for r in rows[len(pre_rows) :] if "agent/mode" in r]
    assert steps == [450, 500, 550, 600]
    # evaluated after the first episode from the checkpoint, then every eval_every
    evals = [r["step"] for r in rows[len(pre_rows) :] if "eval/return_mean" in r]
    assert evals == [450, 600]
    # the change happened at 400 (the env counted on from the checkpoint's step)
    assert all(r["env/gravity"] == 3.0 for r in rows[len(pre_rows) :] if "env/gravity" in r)
    status = json.loads((out / "run.json").read_text())
    assert status["init_from"]["step"] == 400 and status["status"] == "finished"
    if "agent.kind=fast_slow" in agent:  # the oracle flags the change at the start
        new = rows[len(pre_rows) :]
        assert [
            r["switch/change_detected_at"] for r in new if "switch/change_detected_at" in r
        ] == [401]
        assert [r["agent/mode"] for r in new if "agent/mode" in r] == [
            "fast",
            "slow",
            "slow",
            "fast",
        ]
    # the model the new run started from is the pretrained one: its first fit used the
    # pretrained normalizer's data, i.e. D_real holds the 400 pretraining steps + 200
    parts = CheckpointStore(out / "checkpoints").load_latest()["parts"]
    d_real = parts["learner"]["d_real"] if "learner" in parts else parts["d_real"]
    stamps = d_real["rows"]["collected_at"]
    assert stamps.shape[0] == 600 and torch.equal(stamps, torch.arange(600))


def test_sac_keeps_its_policy_while_the_model_adapts(
    pretrain: Path, root: str, tmp_path: Path
) -> None:
    out = _run(
        root,
        tmp_path,
        "delay",
        "agent.kind=sac",
        "sac.retrain_delay=200",
        CHANGE,
        "agent.total_steps=600",
        f"run.init_from={pretrain}",
    ).run_dir.path
    rows = [r for r in read_metrics(out) if r["step"] > 400 and "agent/mode" in r]
    trained = [r["step"] for r in rows if "sac/loss_actor" in r]
    assert trained == [600]  # steps 450-550 lie within 200 steps of the change
    before, after = _learner(pretrain), _learner(out)
    assert after["sac_updates"] == before["sac_updates"] + 50


def test_model_error_probe_reads_a_pretrained_run(
    pretrain: Path, root: str, tmp_path: Path
) -> None:
    out = _run(
        root,
        tmp_path,
        "probe",
        "agent.kind=model_error",
        "agent.total_steps=400",
        f"run.init_from={pretrain}",
    ).run_dir.path
    data = json.loads((out / "model_error.json").read_text())
    assert set(data["sources"]) == {"sac", "random"}
    assert data["step"] == 400 and data["sources"]["random"]["n"] == 100
    assert len(data["sources"]["sac"]["rmse"]) == len(data["dims"]) == 3
    assert (out / "model_error.png").stat().st_size > 0
    assert (out / "model_error_traces.png").stat().st_size > 0


def test_bad_init_from_is_a_clear_error_and_writes_nothing(
    pretrain: Path, root: str, tmp_path: Path
) -> None:
    with pytest.raises(ConfigError, match="not a run directory"):
        _run(
            root,
            tmp_path,
            "a",
            "agent.kind=sac",
            "agent.total_steps=600",
            f"run.init_from={tmp_path}/nothing",
        )
    with pytest.raises(ConfigError, match=r"model.hidden_size: 64 there, 32 here"):
        _run(
            root,
            tmp_path,
            "b",
            "agent.kind=sac",
            "agent.total_steps=600",
            "model.hidden_size=32",
            f"run.init_from={pretrain}",
        )
    with pytest.raises(ConfigError, match="nothing would be left"):
        _run(
            root,
            tmp_path,
            "c",
            "agent.kind=sac",
            "agent.total_steps=400",
            f"run.init_from={pretrain}",
        )
    with pytest.raises(ConfigError, match="name the run to measure"):
        _run(root, tmp_path, "d", "agent.kind=model_error")
    assert not list(tmp_path.iterdir())


def test_seed_placeholder_picks_the_pretraining_of_the_same_seed(
    pretrain: Path, root: str, tmp_path: Path
) -> None:
    from fastslow.experiments.pretrained import load_pretrained

    link = tmp_path / "pre-s3"
    link.symlink_to(pretrain)
    pre = load_pretrained(str(tmp_path / "pre-s{seed}"), seed=3)
    assert pre.step == 400 and pre.run_dir == link
