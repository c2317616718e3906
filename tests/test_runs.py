"""Runs: the quickstart end to end, run directories, W&B offline, Ctrl-C, determinism."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from fastslow.cli import main
from fastslow.config import load_config
from fastslow.experiments import RunDir, read_metrics
from fastslow.experiments.checkpoint import CheckpointStore

TINY = [
    "agent.total_steps=1000",
    "agent.eval_every=500",
    "agent.eval_episodes=1",
    "env.shifts.0.at_step=500",
    "agent.random_steps=250",
    "model.max_epochs=2",
    "model.hidden_size=32",
    "sac.hidden_size=32",
    "sac.rollouts_initial=200",
    "sac.rollouts_per_epoch=100",
    "planner.population=16",
    "planner.elites=4",
    "planner.horizon=4",
    "planner.iterations=2",
    "switching.planner_steps=250",
    "switching.sac_burn_in=0",
]


def run_quickstart(root: str, tmp_path: Path, *extra: str) -> Path:
    args = [
        "run",
        f"{root}/recipes/quickstart_scratch.yaml",
        *TINY,
        f"logging.root_dir={tmp_path}",
        "--no-progress",
        *extra,
    ]
    assert main(args) == 0
    (run,) = [p for p in tmp_path.iterdir() if p.is_dir()]
    return run


def test_quickstart_runs_end_to_end_through_the_gravity_change(root: str, tmp_path: Path) -> None:
    run = run_quickstart(root, tmp_path)
    assert {p.name for p in run.iterdir()} == {
        "config.yaml",
        "metrics.jsonl",
        "run.json",
        "curve.png",
        "checkpoints",
    }
    status = json.loads((run / "run.json").read_text())
    assert status["status"] == "finished" and status["steps"] == 1000
    assert status["checkpoint_step"] == 1000  # the end of the run is always saved
    # the kernels the numbers came from (AVX-512 and AVX2 ones give other numbers)
    assert status["host"]["cpu_capability"] == torch.backends.cpu.get_cpu_capability()
    assert status["host"]["cpu"] and "aten_cpu_capability" in status["host"]
    assert load_config(run / "config.yaml").agent.total_steps == 1000  # resolved config
    rows = read_metrics(run)
    evals = [r for r in rows if "eval/return_mean" in r]
    assert [r["step"] for r in evals] == [250, 500, 1000]
    assert [r["eval/gravity"] for r in evals] == pytest.approx([9.81, 15.0, 15.0])
    modes = [(r["step"], r["agent/mode"]) for r in rows if "agent/mode" in r]
    assert modes == [(250, "random"), (500, "fast"), (750, "slow"), (1000, "fast")]
    train = [r for r in rows if "env/gravity" in r]
    assert {round(r["env/gravity"], 2) for r in train} == {9.81, 15.0}


def test_same_seed_same_metrics(root: str, tmp_path: Path) -> None:
    a = run_quickstart(root, tmp_path / "a", "run.seed=5")
    b = run_quickstart(root, tmp_path / "b", "run.seed=5")
    strip = lambda rows: [  # noqa: E731
        {k: v for k, v in r.items() if k != "time" and not k.startswith("time/")} for r in rows
    ]
    assert strip(read_metrics(a)) == strip(read_metrics(b))


def test_existing_run_dir_is_never_overwritten(
    root: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = run_quickstart(root, tmp_path, "logging.run_name=mine", "agent.kind=random")
    before = (run / "metrics.jsonl").read_bytes()
    args = [
        "run",
        f"{root}/recipes/quickstart_scratch.yaml",
        *TINY,
        f"logging.root_dir={tmp_path}",
        "logging.run_name=mine",
        "--no-progress",
    ]
    assert main(args) == 2
    assert "already exists" in capsys.readouterr().err
    assert (run / "metrics.jsonl").read_bytes() == before


def test_wandb_offline_run_is_written(root: str, tmp_path: Path) -> None:
    run = run_quickstart(root, tmp_path, "logging.wandb.enabled=true", "agent.kind=random")
    status = json.loads((run / "run.json").read_text())
    assert status["wandb_mode"] == "offline"
    offline = list((run / "wandb").glob(f"offline-run-*-{status['wandb_id']}"))
    assert len(offline) == 1
    # the run is tagged with its gravity and seed, so a sweep's runs group in W&B
    record = b"".join(f.read_bytes() for f in offline[0].glob("*.wandb"))
    assert b"gravity=15" in record and b"seed=0" in record


def test_wandb_online_without_server_falls_back_offline_fast(
    root: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("WANDB_API_KEY", "x" * 40)
    monkeypatch.setenv("WANDB_BASE_URL", "http://127.0.0.1:9")  # nothing listens on port 9
    monkeypatch.delenv("WANDB_MODE", raising=False)
    start = time.monotonic()
    with pytest.warns(UserWarning, match="logging offline instead"):
        run = run_quickstart(
            root,
            tmp_path,
            "logging.wandb.enabled=true",
            "logging.wandb.mode=online",
            "agent.kind=random",
        )
    assert time.monotonic() - start < 60
    assert json.loads((run / "run.json").read_text())["wandb_mode"] == "offline"


def test_ctrl_c_saves_a_final_checkpoint_and_a_readable_run_dir(root: str, tmp_path: Path) -> None:
    cmd = [
        sys.executable,
        "-m",
        "fastslow",
        "run",
        f"{root}/recipes/quickstart_scratch.yaml",
        "agent.total_steps=1000000",
        "agent.kind=random",
        "agent.eval_every=500",
        "agent.eval_episodes=1",
        f"logging.root_dir={tmp_path}",
        "--no-progress",
    ]
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        runs = [p for p in tmp_path.iterdir() if p.is_dir()]
        if (
            runs
            and (runs[0] / "metrics.jsonl").exists()
            and len((runs[0] / "metrics.jsonl").read_text().splitlines()) >= 4
        ):
            break
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    rd = RunDir(runs[0])
    assert rd.status() == "interrupted"
    rows = read_metrics(rd.path)
    assert len(rows) >= 4 and rows[0]["step"] == 0
    # Ctrl-C let the episode finish and saved a checkpoint of the last logged step.
    assert "saving a checkpoint" in err
    saved = CheckpointStore(rd.path / "checkpoints").load_latest()
    assert saved["step"] == rows[-1]["step"] == rd.read_status()["checkpoint_step"]


def test_host_info_names_the_kernel_override(monkeypatch: pytest.MonkeyPatch) -> None:
    from fastslow.experiments.rundir import host_info

    monkeypatch.setenv("ATEN_CPU_CAPABILITY", "avx2")
    assert host_info()["aten_cpu_capability"] == "avx2"
    monkeypatch.delenv("ATEN_CPU_CAPABILITY")
    assert host_info()["aten_cpu_capability"] is None
    # torch reads the override when it starts: a fresh process records the lower level
    code = "import json; from fastslow.experiments.rundir import host_info; "
    code += "print(json.dumps(host_info()))"
    env = {**os.environ, "ATEN_CPU_CAPABILITY": "avx2"}
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    ).stdout
    host = json.loads(out)
    assert host["aten_cpu_capability"] == "avx2"
    assert host["cpu_capability"] in ("AVX2", "DEFAULT")  # AVX2, or less where the CPU lacks it
