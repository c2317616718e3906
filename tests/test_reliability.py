"""Faults lose nothing: bad checkpoints, failed writes, non-finite losses, bad tensors."""

from __future__ import annotations

import errno
import json
import os
import warnings
from pathlib import Path

import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tensordict import TensorDict

from fastslow import keys
from fastslow.agents.common import extend_real, make_real_buffer
from fastslow.cli import main
from fastslow.config import Config, load_config
from fastslow.experiments import checkpoint as ckmod
from fastslow.experiments import read_metrics, run_experiment
from fastslow.experiments.checkpoint import CheckpointError, CheckpointStore
from fastslow.experiments.runner import NonFiniteLossError, resume_experiment
from fastslow.models import DynamicsModule, EnsembleTrainer, GaussianEnsemble
from fastslow.planners import CEMOptimizer, ModelReturn, PlannerPolicy
from fastslow.sac import SACUpdate
from fastslow.switching import FastSlowPolicy

RANDOM = [
    "env.name=Pendulum-v1",
    "env.max_episode_steps=200",
    "env.shifts=[]",
    "agent.kind=random",
    "agent.eval_every=400",
    "agent.eval_episodes=1",
    "checkpoint.every=400",
    "checkpoint.keep=3",
    "logging.progress=false",
]


def _cfg(root: str, tmp: Path, name: str, *extra: str) -> Config:
    return load_config(
        f"{root}/recipes/quickstart.yaml",
        [*RANDOM, f"logging.root_dir={tmp}", f"logging.run_name={name}", *extra],
    )


def _values(run: Path) -> list[dict]:
    return [
        {k: v for k, v in r.items() if k != "time" and not k.startswith("time/")}
        for r in read_metrics(run)
    ]


# ------------------------------------------------------------------ checkpoint files
def test_store_keeps_the_newest_and_reads_back(tmp_path: Path) -> None:
    store = CheckpointStore(tmp_path, keep=2)
    for step in (100, 200, 300):
        store.save(step, {"step": step, "w": torch.full((3,), float(step))})
    assert [p.name for p in store.files()] == ["ckpt-000000200.pt", "ckpt-000000300.pt"]
    assert torch.equal(store.load_latest()["w"], torch.full((3,), 300.0))
    assert not list(tmp_path.glob(".*.tmp"))


@pytest.mark.parametrize("damage", ["truncate", "flip", "header", "empty"])
def test_damaged_checkpoint_is_named_and_the_previous_one_used(tmp_path: Path, damage: str) -> None:
    store = CheckpointStore(tmp_path, keep=2)
    store.save(100, {"step": 100})
    latest = store.save(200, {"step": 200, "w": torch.arange(1000.0)})
    raw = bytearray(latest.read_bytes())
    if damage == "truncate":
        raw = raw[: len(raw) // 2]
    elif damage == "flip":
        raw[-100] ^= 0xFF
    elif damage == "header":
        raw[:5] = b"JUNK!"
    else:
        raw = bytearray()
    latest.write_bytes(bytes(raw))
    with pytest.raises(CheckpointError, match=latest.name):
        store.load(latest)
    with pytest.warns(UserWarning, match="falling back to the previous checkpoint"):
        assert store.load_latest()["step"] == 100


def test_no_readable_checkpoint_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match="no checkpoint"):
        CheckpointStore(tmp_path / "none").load_latest()
    store = CheckpointStore(tmp_path, keep=2)
    store.save(1, {"step": 1}).write_bytes(b"")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(CheckpointError, match="no readable checkpoint"):
            store.load_latest()


def test_failed_write_leaves_the_last_good_checkpoint(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    store = CheckpointStore(tmp_path, keep=1)
    good = store.save(100, {"step": 100})
    before = good.read_bytes()

    def full_disk(fd: int) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(ckmod.os, "fsync", full_disk)
    with pytest.raises(OSError, match="No space"):
        store.save(200, {"step": 200})
    monkeypatch.undo()
    assert store.files() == [good] and good.read_bytes() == before
    assert not list(tmp_path.glob(".*.tmp"))
    assert store.load_latest()["step"] == 100


def test_run_goes_on_when_a_checkpoint_cannot_be_written(
    root: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    real_save, calls = CheckpointStore.save, []

    def flaky(self, step, payload):
        calls.append(step)
        if step == 800:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_save(self, step, payload)

    monkeypatch.setattr(CheckpointStore, "save", flaky)
    cfg = _cfg(root, tmp_path, "flaky", "agent.total_steps=1200")
    with pytest.warns(UserWarning, match="step 800 could not be written.*step 400"):
        result = run_experiment(cfg)
    store = CheckpointStore(result.run_dir.path / "checkpoints", keep=3)
    assert calls == [400, 800, 1200]
    assert [p.name for p in store.files()] == ["ckpt-000000400.pt", "ckpt-000001200.pt"]
    assert result.run_dir.status() == "finished"


# ----------------------------------------------------------------------------- resume
def test_resume_falls_back_past_a_corrupted_checkpoint(root: str, tmp_path: Path) -> None:
    want = _values(
        run_experiment(_cfg(root, tmp_path, "ref", "agent.total_steps=1600")).run_dir.path
    )
    run = run_experiment(_cfg(root, tmp_path, "short", "agent.total_steps=1200")).run_dir.path
    latest = run / "checkpoints" / "ckpt-000001200.pt"
    latest.write_bytes(latest.read_bytes()[:-10])  # cut short
    with pytest.warns(UserWarning, match="ckpt-000001200.pt: checksum mismatch"):
        resume_experiment(run, overrides=["agent.total_steps=1600"], progress=False)
    assert _values(run) == want  # extended from the step-800 checkpoint to 1600
    status = json.loads((run / "run.json").read_text())
    assert status["resumes"][0]["from_step"] == 800
    assert status["status"] == "finished"
    assert (run / "metrics.discarded.jsonl").exists()  # the lines after step 800, set aside
    assert load_config(run / "config.yaml").agent.total_steps == 1600


def test_resume_errors_are_one_line(
    root: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = run_experiment(_cfg(root, tmp_path, "done", "agent.total_steps=400")).run_dir.path
    cases = {
        (str(tmp_path / "nowhere"),): "not a run directory",
        (str(run),): "nothing to resume",
        (str(run), "model.lr=0.1"): "takes only agent.total_steps",
        (str(run), "agent.total_steps=-5"): "agent.total_steps",
    }
    for args, message in cases.items():
        assert main(["run", "--resume", *args, "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, err
    os.remove(run / "checkpoints" / "ckpt-000000400.pt")
    assert main(["run", "--resume", str(run), "agent.total_steps=800"]) == 2
    assert "no checkpoint" in capsys.readouterr().err


# ------------------------------------------------------------------- non-finite losses
def _nan_at(monkeypatch: pytest.MonkeyPatch, update: int, times: int) -> list[int]:
    real, fired = SACUpdate.__call__, []

    def poisoned(self, batch, **kw):
        if self.count == update and len(fired) < times:
            fired.append(self.count)
            raise FloatingPointError(
                f"SACUpdate: non-finite loss_qvalue at update {self.count}; no step taken"
            )
        return real(self, batch, **kw)

    monkeypatch.setattr(SACUpdate, "__call__", poisoned)
    return fired


SAC_TINY = [
    "agent.kind=sac",
    "sac.model_based=false",
    "sac.hidden_size=16",
    "sac.updates_per_step=1",
    "agent.random_steps=400",
    "agent.total_steps=1200",
]


def test_non_finite_sac_loss_stops_naming_component_and_step(
    root: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _nan_at(monkeypatch, update=300, times=1)  # in the episode after step 400
    cfg = _cfg(root, tmp_path, "nan", *SAC_TINY)
    with pytest.raises(NonFiniteLossError, match=r"SACUpdate.*update 300.*after real step 400"):
        run_experiment(cfg)
    run = tmp_path / "nan"
    assert json.loads((run / "run.json").read_text())["status"] == "failed"
    assert CheckpointStore(run / "checkpoints").load_latest()["step"] == 400
    assert [r["step"] for r in read_metrics(run) if "agent/mode" in r] == [200, 400]


def test_non_finite_sac_loss_rolls_back_by_config(
    root: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    fired = _nan_at(monkeypatch, update=300, times=1)
    cfg = _cfg(root, tmp_path, "rollback", *SAC_TINY, "checkpoint.on_nan=rollback")
    with pytest.warns(UserWarning, match="rolling back to the checkpoint at step 400"):
        result = run_experiment(cfg)
    assert fired == [300]
    status = result.run_dir.read_status()
    assert status["status"] == "finished" and status["rollbacks"] == 1
    steps = [r["step"] for r in read_metrics(result.run_dir.path) if "agent/mode" in r]
    assert steps == [200, 400, 600, 800, 1000, 1200]  # nothing logged twice


def test_rollbacks_are_bounded(root: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    fired = _nan_at(monkeypatch, update=300, times=100)
    cfg = _cfg(
        root,
        tmp_path,
        "bounded",
        *SAC_TINY,
        "checkpoint.on_nan=rollback",
        "checkpoint.max_rollbacks=2",
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(NonFiniteLossError, match="SACUpdate"):
            run_experiment(cfg)
    assert len(fired) == 3


def test_non_finite_model_loss_stops_the_fit() -> None:
    model = GaussianEnsemble(3, 1, members=2, elites=1, hidden_size=8)
    with torch.no_grad():
        next(model.parameters()).fill_(float("nan"))
    data = TensorDict(
        {
            keys.OBSERVATION: torch.randn(64, 3),
            keys.ACTION: torch.rand(64, 1),
            keys.NEXT: {keys.OBSERVATION: torch.randn(64, 3), keys.REWARD: torch.randn(64, 1)},
        },
        [64],
    )
    with pytest.raises(FloatingPointError, match=r"EnsembleTrainer\.fit: non-finite model loss"):
        EnsembleTrainer(model, max_epochs=2).fit(data)


# ------------------------------------------------------------------------ bad tensors
def _model() -> GaussianEnsemble:
    return GaussianEnsemble(3, 1, members=2, elites=2, hidden_size=8)


def _planner() -> PlannerPolicy:
    low, high = -torch.ones(1), torch.ones(1)
    return PlannerPolicy(
        CEMOptimizer(3, low, high, population=8, elites=2, iterations=1), ModelReturn(_model())
    )


def _fast_slow() -> FastSlowPolicy:
    from tensordict.nn import TensorDictModule

    fast = TensorDictModule(lambda o: o[..., :1].tanh(), [keys.OBSERVATION], [keys.ACTION])
    return FastSlowPolicy(fast, _planner())


NAN = float("nan")
BAD = {
    "DynamicsModule, wrong observation size": (
        lambda: DynamicsModule(_model()),
        {keys.OBSERVATION: torch.zeros(4, 2), keys.ACTION: torch.zeros(4, 1)},
        ValueError,
        r"DynamicsModule: 'observation' must have shape \[\.\.\., 3\], got \(4, 2\)",
    ),
    "DynamicsModule, integer action": (
        lambda: DynamicsModule(_model()),
        {keys.OBSERVATION: torch.zeros(4, 3), keys.ACTION: torch.zeros(4, 1, dtype=torch.int64)},
        TypeError,
        r"DynamicsModule: 'action' must be a floating-point tensor, got torch.int64",
    ),
    "DynamicsModule, NaN action": (
        lambda: DynamicsModule(_model()),
        {keys.OBSERVATION: torch.zeros(4, 3), keys.ACTION: torch.tensor([[0.0], [NAN], [0], [0]])},
        ValueError,
        r"DynamicsModule: 'action' holds 1 non-finite",
    ),
    "DynamicsModule, missing action": (
        lambda: DynamicsModule(_model()),
        {keys.OBSERVATION: torch.zeros(4, 3)},
        KeyError,
        r"DynamicsModule: the TensorDict has no 'action'",
    ),
    "DynamicsModule, mismatched batch": (
        lambda: DynamicsModule(_model()),
        {keys.OBSERVATION: torch.zeros(4, 3), keys.ACTION: torch.zeros(4, 5, 1)},
        ValueError,
        r"DynamicsModule: 'observation' \(4, 3\) and 'action' \(4, 5, 1\)",
    ),
    "PlannerPolicy, NaN observation": (
        _planner,
        {keys.OBSERVATION: torch.tensor([0.0, NAN, 0.0])},
        ValueError,
        r"PlannerPolicy: 'observation' holds 1 non-finite",
    ),
    "PlannerPolicy, wrong observation size": (
        _planner,
        {keys.OBSERVATION: torch.zeros(5)},
        ValueError,
        r"PlannerPolicy: 'observation' must have shape \[\.\.\., 3\], got \(5,\)",
    ),
    "FastSlowPolicy, Inf observation": (
        _fast_slow,
        {keys.OBSERVATION: torch.tensor([0.0, float("inf"), 0.0])},
        ValueError,
        r"FastSlowPolicy: 'observation' holds 1 non-finite",
    ),
    "FastSlowPolicy, integer observation": (
        _fast_slow,
        {keys.OBSERVATION: torch.zeros(3, dtype=torch.int32)},
        TypeError,
        r"FastSlowPolicy: 'observation' must be a floating-point tensor",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_tensors_get_an_error_naming_module_and_key(case: str) -> None:
    make, data, error, message = BAD[case]
    batch = data[keys.OBSERVATION].shape[:1] if data[keys.OBSERVATION].ndim > 1 else []
    with pytest.raises(error, match=message):
        make()(TensorDict(data, batch))


def test_nan_from_the_env_never_enters_d_real() -> None:
    buffer = make_real_buffer(Config())
    batch = TensorDict(
        {
            keys.OBSERVATION: torch.zeros(4, 3),
            keys.ACTION: torch.zeros(4, 1),
            keys.NEXT: {
                keys.OBSERVATION: torch.zeros(4, 3),
                keys.REWARD: torch.tensor([[0.0], [NAN], [0.0], [0.0]]),
                keys.DONE: torch.zeros(4, 1, dtype=torch.bool),
                keys.TERMINATED: torch.zeros(4, 1, dtype=torch.bool),
            },
        },
        [4],
    )
    with pytest.raises(ValueError, match=r"D_real: \('next', 'reward'\) holds 1 non-finite"):
        extend_real(buffer, batch, 0)
    assert len(buffer) == 0


# --------------------------------------------------------------- fuzzed checkpoint bytes
_GOOD = {"step": 7, "w": torch.arange(64.0), "rng": torch.get_rng_state()}


@settings(
    max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    edits=st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 255)), max_size=4),
    cut=st.one_of(st.none(), st.integers(0, 10**6)),
)
def test_fuzzed_checkpoint_bytes_read_back_whole_or_raise_checkpoint_error(
    tmp_path: Path, edits: list[tuple[int, int]], cut: int | None
) -> None:
    path = CheckpointStore(tmp_path, keep=1).save(7, _GOOD)
    raw = bytearray(path.read_bytes())
    for pos, byte in edits:
        raw[pos % len(raw)] = byte
    if cut is not None:
        raw = raw[: cut % (len(raw) + 1)]
    path.write_bytes(bytes(raw))
    try:
        got = CheckpointStore.load(path)
    except CheckpointError as exc:
        assert path.name in str(exc)
    else:  # only edits that changed nothing read back, and then exactly
        assert got["step"] == 7 and torch.equal(got["w"], _GOOD["w"])


def test_resume_continues_the_same_wandb_run(root: str, tmp_path: Path) -> None:
    cfg = _cfg(root, tmp_path, "wb", "agent.total_steps=400", "logging.wandb.enabled=true")
    run = run_experiment(cfg).run_dir
    first = run.read_status()["wandb_id"]
    resume_experiment(run.path, overrides=["agent.total_steps=800"], progress=False)
    status = run.read_status()
    assert status["wandb_id"] == first and status["status"] == "finished"
    assert [r["step"] for r in read_metrics(run.path) if "agent/mode" in r] == [200, 400, 600, 800]
