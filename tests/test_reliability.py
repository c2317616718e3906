"""Faults lose nothing: bad checkpoints, failed writes, non-finite losses, bad tensors.

The tests after "through the CLI" run ``python -m fastslow run`` as its own process: a
second Ctrl-C, a non-finite loss's exit, W&B online against a server that never answers.
"""

from __future__ import annotations

import errno
import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tensordict import TensorDict

from fastslow import keys
from fastslow.agents import extend_real, make_real_buffer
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
        f"{root}/recipes/quickstart_scratch.yaml",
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
    assert status["resumes"][0]["host"]["cpu_capability"] == status["host"]["cpu_capability"]
    assert status["status"] == "finished"
    assert (run / "metrics.discarded.jsonl").exists()  # the lines after step 800, set aside
    assert load_config(run / "config.yaml").agent.total_steps == 1600


def test_resume_from_a_mid_episode_checkpoint_warns(root: str, tmp_path: Path) -> None:
    # InvertedPendulum under random actions falls within ~10 steps: a 200-step
    # collector batch ends mid-episode, and so does the checkpoint taken after it.
    cfg = _cfg(root, tmp_path, "mid", "env.name=InvertedPendulum-v5", "agent.total_steps=400")
    run = run_experiment(cfg).run_dir.path
    assert CheckpointStore(run / "checkpoints").load_latest()["boundary"] is False
    with pytest.warns(UserWarning, match="step 400 was taken mid-episode.*not bit-identical"):
        resume_experiment(run, overrides=["agent.total_steps=600"], progress=False)
    assert json.loads((run / "run.json").read_text())["status"] == "finished"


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
    err = capsys.readouterr().err
    assert f"cannot resume {run}: no checkpoint in" in err and err.count("\n") == 1, err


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


def test_non_finite_sac_loss_takes_no_step() -> None:
    from fastslow.sac.networks import make_sac

    sac = make_sac(3, -torch.ones(1), torch.ones(1), hidden_size=16)
    update = SACUpdate(sac, nan_check_every=1)
    batch = TensorDict(
        {
            keys.OBSERVATION: torch.randn(8, 3),
            keys.ACTION: torch.rand(8, 1),
            keys.NEXT: {
                keys.OBSERVATION: torch.randn(8, 3),
                keys.REWARD: torch.randn(8, 1),
                keys.DONE: torch.zeros(8, 1, dtype=torch.bool),
                keys.TERMINATED: torch.zeros(8, 1, dtype=torch.bool),
            },
        },
        [8],
    )
    update(batch)
    before = {k: v.clone() for k, v in sac.loss.state_dict().items()}

    def adam_steps() -> list[float]:
        return [float(st["step"]) for o in update.optimizers().values() for st in o.state.values()]

    adam = adam_steps()
    batch[keys.NEXT, keys.REWARD][3] = float("nan")
    with pytest.raises(FloatingPointError, match=r"non-finite loss_qvalue.* at update 1; no step"):
        update(batch)
    after = sac.loss.state_dict()
    assert all(torch.equal(v, after[k]) for k, v in before.items())  # targets included
    assert update.count == 1 and adam_steps() == adam == [1.0] * len(adam)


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
    buffer = make_real_buffer(Config().agent.buffer_size)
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


# ------------------------------------------------------------------- through the CLI
# Each of these runs `python -m fastslow run ...` as its own process, as a user would.
# One torch thread: on a busy 2-core machine two threads per process oversubscribe the
# cores and an SAC update gets ~10x slower.
CLI_SAC = [
    "env.name=Pendulum-v1",
    "env.max_episode_steps=50",
    "env.shifts=[]",
    "agent.kind=sac",
    "sac.model_based=false",
    "sac.hidden_size=16",
    "sac.batch_size=64",
    "sac.updates_per_step=4",
    "agent.random_steps=100",  # the first episode (steps 1-50) is random, no updates
    "agent.eval_every=1000000",
    "agent.eval_episodes=1",
    "checkpoint.every=50",
    "run.threads=1",
]


class _Cli:
    """``python -m fastslow run ARGS --no-progress`` in a subprocess, stderr timed per line.

    Args:
        root: The repository root (put on ``PYTHONPATH``).
        args: What follows ``fastslow run``.
        env: Environment variables set on top of this process's.
        unset: Environment variables removed.

    Attributes:
        proc: The process.
        lines: ``(time.monotonic(), line)`` for every stderr line read so far.
        started: ``time.monotonic()`` when the process was started.
    """

    def __init__(
        self,
        root: str,
        args: list[str],
        env: dict[str, str] | None = None,
        unset: tuple[str, ...] = (),
    ) -> None:
        full = {**os.environ, "PYTHONUNBUFFERED": "1", "PYTHONPATH": root, **(env or {})}
        self.started = time.monotonic()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "fastslow", "run", *args, "--no-progress"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            env={k: v for k, v in full.items() if k not in unset},
        )
        self.lines: list[tuple[float, str]] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.lines.append((time.monotonic(), line))

    def wait_for(self, ready: Callable[[], bool], what: str, timeout: float = 60) -> float:
        """Poll until ``ready()`` is true; the time it first was."""
        deadline = time.monotonic() + timeout
        while not ready():
            assert self.proc.poll() is None, f"exited {self.proc.returncode}: {self.err}"
            assert time.monotonic() < deadline, f"not {what} after {timeout} s"
            time.sleep(0.01)
        return time.monotonic()

    def wait_line(self, text: str, timeout: float = 60) -> float:
        """Wait until a stderr line holds ``text``; the time it was read."""
        deadline = time.monotonic() + timeout
        while not (hit := [t for t, line in self.lines if text in line]):
            assert self.proc.poll() is None or self._reader.is_alive(), self.err
            assert time.monotonic() < deadline, f"no {text!r} on stderr after {timeout} s"
            time.sleep(0.01)
        return hit[0]

    def finish(self, timeout: float) -> float:
        """Wait for the exit (at most ``timeout`` s); the time it exited."""
        self.proc.wait(timeout=timeout)
        ended = time.monotonic()
        self._reader.join(timeout=10)
        return ended

    @property
    def err(self) -> str:
        """Everything read from stderr so far."""
        return "".join(line for _, line in self.lines)


def _status(run: Path) -> dict:
    """``run.json`` (written atomically), or ``{}`` before it exists."""
    try:
        return json.loads((run / "run.json").read_text())
    except FileNotFoundError:
        return {}


@pytest.fixture
def one_torch_thread() -> Iterator[None]:
    """Restore torch's thread count after an in-process run that set ``run.threads``."""
    threads = torch.get_num_threads()
    yield
    torch.set_num_threads(threads)


def test_second_ctrl_c_stops_at_once_with_the_last_checkpoint_intact(
    root: str, tmp_path: Path, one_torch_thread: None
) -> None:
    run = tmp_path / "twice"
    cli = _Cli(
        root,
        [
            f"{root}/recipes/quickstart_scratch.yaml",
            *CLI_SAC,
            "sac.updates_per_step=8",
            "agent.total_steps=1000000",
            f"logging.root_dir={tmp_path}",
            "logging.run_name=twice",
        ],
    )
    # The step-50 checkpoint is saved (run.json names it, the save's last act). A Ctrl-C
    # now would still land in that episode's end (and stop the run there, rightly);
    # 0.1 s later the run is in its second episode, which collects 50 steps and then
    # trains 400 SAC updates (seconds on this machine).
    cli.wait_for(lambda: _status(run).get("checkpoint_step") == 50, "checkpointed at 50")
    time.sleep(0.1)
    cli.proc.send_signal(signal.SIGINT)
    cli.wait_line("finishing this episode", timeout=10)  # the first Ctrl-C was heard
    time.sleep(0.05)
    # The first Ctrl-C did not stop the run: it is finishing its episode.
    assert "fastslow: interrupted" not in cli.err and cli.proc.poll() is None, cli.err
    cli.proc.send_signal(signal.SIGINT)
    second = time.monotonic()
    ended = cli.finish(timeout=10)
    said = cli.wait_line("fastslow: interrupted", timeout=1)
    print(f"'interrupted' {said - second:.2f} s, exit {ended - second:.2f} s after Ctrl-C 2")
    assert ended - second < 10, f"{ended - second:.1f} s after the second Ctrl-C"
    assert cli.proc.returncode == 130, cli.err
    assert "Traceback" not in cli.err and "fastslow: interrupted" in cli.err
    # It stopped at once: the episode was not finished and no new checkpoint written.
    store = CheckpointStore(run / "checkpoints")
    assert [p.name for p in store.files()] == ["ckpt-000000050.pt"]
    assert not list((run / "checkpoints").glob(".*.tmp"))
    assert store.load_latest()["step"] == 50
    status = json.loads((run / "run.json").read_text())
    assert status["status"] == "interrupted" and status["checkpoint_step"] == 50
    assert max(r["step"] for r in read_metrics(run)) == 50
    # ... and that checkpoint resumes through the CLI (one more episode).
    assert main(["run", "--resume", str(run), "agent.total_steps=100", "--no-progress"]) == 0
    status = json.loads((run / "run.json").read_text())
    assert status["status"] == "finished" and status["resumes"][0]["from_step"] == 50
    assert [r["step"] for r in read_metrics(run) if "agent/mode" in r] == [50, 100]


@pytest.mark.parametrize(
    ("component", "extra", "message"),
    [
        (
            "sac",
            ["sac.learning_rate=1e30"],
            r"SACUpdate: non-finite loss_\w+(, loss_\w+)* at update 1; no step taken",
        ),
        (
            "model",
            [
                "sac.model_based=true",  # the model's first fit is at real step 100
                "model.learning_rate=1e30",
                "model.hidden_size=16",
                "model.ensemble_size=3",
                "model.num_elites=2",
            ],
            r"EnsembleTrainer\.fit: non-finite model loss at epoch \d+, minibatch \d+; "
            r"no step taken",
        ),
    ],
    ids=["sac", "model"],
)
def test_non_finite_loss_through_the_cli_exits_1_naming_component_and_step(
    root: str, tmp_path: Path, component: str, extra: list[str], message: str
) -> None:
    # A learning rate of 1e30: the first optimizer step (SAC's or the model's, after the
    # second episode, real step 100) sends the weights to ~1e30; the next loss overflows.
    # The run stops there, before step 100 is logged, keeping the step-50 checkpoint.
    run = tmp_path / component
    cli = _Cli(
        root,
        [
            f"{root}/recipes/quickstart_scratch.yaml",
            *CLI_SAC,
            *extra,
            "agent.total_steps=200",
            f"logging.root_dir={tmp_path}",
            f"logging.run_name={component}",
        ],
    )
    cli.finish(timeout=120)
    assert cli.proc.returncode == 1, cli.err
    (line,) = [ln for ln in cli.err.splitlines() if ln.startswith("fastslow: error:")]
    print(line)
    assert re.fullmatch(
        rf"fastslow: error: run stopped: {message} \(after real step 50, the last one logged\)",
        line,
    ), line
    assert "Traceback" not in cli.err
    assert json.loads((run / "run.json").read_text())["status"] == "failed"
    assert CheckpointStore(run / "checkpoints").load_latest()["step"] == 50


@pytest.fixture
def silent_server() -> Iterator[str]:
    """``http://127.0.0.1:PORT`` of a server that never answers a connection attempt.

    A socket listening with a backlog of 0 whose one accept slot is taken by a
    connection nobody accepts: the kernel drops every further SYN, so a client's
    ``connect`` waits until its own timeout (the worst case of an unreachable server:
    no "connection refused" comes back).
    """
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen(0)
        port = server.getsockname()[1]
        with socket.create_connection(("127.0.0.1", port), timeout=5):
            yield f"http://127.0.0.1:{port}"


def test_wandb_server_that_never_answers_warns_within_3_s_and_logs_offline(
    root: str, tmp_path: Path, silent_server: str
) -> None:
    run = tmp_path / "wb"
    cli = _Cli(
        root,
        [
            f"{root}/recipes/quickstart_scratch.yaml",
            *CLI_SAC,
            "agent.kind=random",
            "agent.random_steps=50",
            "agent.total_steps=50",
            "logging.wandb.enabled=true",
            "logging.wandb.mode=online",
            f"logging.root_dir={tmp_path}",
            "logging.run_name=wb",
        ],
        env={"WANDB_API_KEY": "x" * 40, "WANDB_BASE_URL": silent_server},
        unset=("WANDB_MODE",),  # conftest's offline would win over logging.wandb.mode
    )
    created = cli.wait_for((run / "run.json").exists, "made")  # W&B is set up next
    warned = cli.wait_line("logging offline instead", timeout=30)
    ended = cli.finish(timeout=120)
    print(
        f"run dir at {created - cli.started:.1f} s, warning at {warned - cli.started:.1f} s "
        f"({warned - created:.2f} s later), exit at {ended - cli.started:.1f} s"
    )
    # The check's connection timeout is 3 s; the rest is the setup between the run
    # directory and the W&B logger (0.4 s with a server that refuses at once).
    assert warned - created < 3 + 2
    assert cli.proc.returncode == 0, cli.err
    assert re.search(r"mode=online but cannot reach 127\.0\.0\.1:\d+ \(timed out\)", cli.err)
    status = json.loads((run / "run.json").read_text())
    assert status["wandb_mode"] == "offline" and status["status"] == "finished"
    assert list((run / "wandb").glob(f"offline-run-*-{status['wandb_id']}"))


def test_wandb_online_without_a_key_is_refused_at_once(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from fastslow.experiments.rundir import _wandb_reachable

    monkeypatch.delenv("WANDB_API_KEY", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))  # no ~/.netrc from `wandb login`
    start = time.monotonic()
    assert "no W&B API key" in (_wandb_reachable() or "")
    assert time.monotonic() - start < 0.5  # no connection is tried
