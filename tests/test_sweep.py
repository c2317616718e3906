"""Sweeps: expansion, the local and the Ray launcher, skipping and resuming on re-launch."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from fastslow.cli import main
from fastslow.config import ConfigError
from fastslow.experiments.sweep import (
    LocalLauncher,
    RayLauncher,
    SweepError,
    plan_sweep,
    run_sweep,
)

TINY = [
    "agent.kind=random",
    "env.name=fastslow/PointMass-v0",
    "env.max_episode_steps=50",
    "agent.total_steps=100",
    "env.shifts=[]",  # the quickstart's change at 3,500 lies beyond this budget
    "agent.eval_every=50",
    "agent.eval_episodes=1",
    "checkpoint.every=50",
]


def _recipe(root: str) -> str:
    return f"{root}/recipes/quickstart_scratch.yaml"


def _sweep(root: str, tmp: Path, *args: str) -> int:
    return main(["sweep", _recipe(root), *TINY, "--root", str(tmp), *args])


def test_points_are_the_grid_times_the_seeds(root: str, tmp_path: Path) -> None:
    sweep_dir, points = plan_sweep(
        _recipe(root),
        overrides=[*TINY, "env.shifts=[{at_step: 50, gravity: 15.0}]"],
        seeds=[0, 1],
        grid=["env.shifts.0.gravity=5,15", "sac.batch_size=64,128"],
        root=tmp_path,
    )
    assert sweep_dir == tmp_path
    assert len(points) == 8 and len({p.path for p in points}) == 8
    assert points[0].name == "gravity=5-batch_size=64-s0"
    assert "env.shifts.0.gravity=5" in points[0].overrides
    assert "run.seed=1" in points[1].overrides
    with pytest.raises(SweepError, match="KEY=V1,V2"):
        plan_sweep(_recipe(root), grid=["env.shifts.0.gravity"], root=tmp_path)
    with pytest.raises(ConfigError, match=r"sweep point gravity=-1-s0: .*gravity"):
        plan_sweep(_recipe(root), grid=["env.shifts.0.gravity=-1"], root=tmp_path)
    with pytest.raises(SweepError, match="run the pretraining first"):
        plan_sweep(_recipe(root), overrides=[f"run.init_from={tmp_path}/pre-s{{seed}}"])


def test_local_sweep_runs_then_skips_finished_and_resumes_stopped(
    root: str, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    assert _sweep(root, tmp_path, "--seeds", "0", "1", "--jobs", "2") == 0
    runs = sorted(p for p in tmp_path.iterdir() if p.is_dir())
    assert [p.name for p in runs] == ["s0", "s1"]
    for run in runs:
        status = json.loads((run / "run.json").read_text())
        assert status["status"] == "finished" and status["steps"] == 100
    manifest = json.loads((tmp_path / "sweep.json").read_text())
    assert [p["rc"] for p in manifest["points"]] == [0, 0]
    # the sweep's directory is what `fastslow plot` reads
    assert main(["plot", str(tmp_path), "--figure", "5", "--out", str(tmp_path / "plots")]) == 0
    assert "| quickstart_scratch | 9.81 | 2 |" in capsys.readouterr().out
    assert (tmp_path / "plots" / "fig5.pdf").stat().st_size > 0
    capsys.readouterr()

    # s1 "was stopped" after its step-50 checkpoint: the re-launch resumes it only
    status = json.loads((runs[1] / "run.json").read_text())
    (runs[1] / "run.json").write_text(json.dumps({**status, "status": "interrupted"}))
    for ck in (runs[1] / "checkpoints").glob("ckpt-000000100.pt"):
        ck.unlink()
    before = (runs[0] / "metrics.jsonl").read_bytes()
    assert _sweep(root, tmp_path, "--seeds", "0", "1", "--jobs", "2") == 0
    out = capsys.readouterr().out
    assert "skip    s0 (finished)" in out and "resume  s1" in out
    assert (runs[0] / "metrics.jsonl").read_bytes() == before  # untouched
    status = json.loads((runs[1] / "run.json").read_text())
    assert status["status"] == "finished" and status["resumes"][0]["from_step"] == 50


def test_failed_runs_are_reported_and_retried_only_when_asked(
    root: str, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    assert _sweep(root, tmp_path, "--seeds", "0") == 0
    run = tmp_path / "s0"
    status = json.loads((run / "run.json").read_text())
    (run / "run.json").write_text(json.dumps({**status, "status": "failed"}))
    capsys.readouterr()
    assert _sweep(root, tmp_path, "--seeds", "0") == 1  # failed before: not retried
    assert "failed  s0 (failed before" in capsys.readouterr().out
    assert _sweep(root, tmp_path, "--seeds", "0", "--retry-failed") == 0
    assert (tmp_path / "s0.failed-1" / "metrics.jsonl").exists()  # kept aside
    assert json.loads((run / "run.json").read_text())["status"] == "finished"


def test_a_run_that_fails_makes_the_sweep_fail(root: str, tmp_path: Path) -> None:
    launcher = LocalLauncher(jobs=1)
    sweep_dir, points = plan_sweep(_recipe(root), overrides=TINY, seeds=[0], root=tmp_path)
    points[0].overrides.append("env.max_episode_steps=0")  # invalid at run time
    run_sweep(_recipe(root), points, launcher, sweep_dir=sweep_dir, echo=lambda m: None)
    assert points[0].rc == 2
    assert "env.max_episode_steps" in (tmp_path / "s0.log").read_text()


def test_ray_launcher_runs_a_sweep_on_a_local_instance(root: str, tmp_path: Path) -> None:
    pytest.importorskip("ray")
    # the Ray workers start `python -m fastslow` from this checkout
    os.environ["PYTHONPATH"] = root + os.pathsep + os.environ.get("PYTHONPATH", "")
    sweep_dir, points = plan_sweep(_recipe(root), overrides=TINY, seeds=[0, 1], root=tmp_path)
    run_sweep(
        _recipe(root), points, RayLauncher(num_cpus=2), sweep_dir=sweep_dir, echo=lambda m: None
    )
    assert [p.rc for p in points] == [0, 0]
    for p in points:
        assert json.loads((p.path / "run.json").read_text())["status"] == "finished"


def test_sweep_cli_help_and_dry_run(root: str, tmp_path: Path) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "fastslow", "sweep", "--help"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "--launcher {local,ray}" in out and "--grid" in out
    assert _sweep(root, tmp_path, "--seeds", "3", "--dry-run") == 0
    assert not list(tmp_path.iterdir())


def test_sweep_overrides_may_follow_the_options(
    root: str, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """`fastslow sweep R --seeds 0 --grid K=a,b key=value`: the override counts (it was
    refused as an unrecognized argument); anything else after the options is an error."""
    assert _sweep(root, tmp_path, "--seeds", "0", "--dry-run", "agent.eval_episodes=2") == 0
    assert "agent.eval_episodes=2" in capsys.readouterr().out
    # right after the seeds (argparse gave them to --seeds, which refused them as ints),
    # and in the order typed: the last of the same key wins
    args = ("--seeds", "0", "1", "agent.eval_episodes=3", "--dry-run", "agent.eval_episodes=2")
    assert _sweep(root, tmp_path, *args) == 0
    plan = capsys.readouterr().out
    assert plan.count("agent.eval_episodes=3 agent.eval_episodes=2") == 2, plan
    assert "run.seed=0" in plan and "run.seed=1" in plan, plan
    # the same token twice with another value between: each keeps its own place
    args = ("e=3", "--seeds", "0", "e=2", "--dry-run", "e=3")
    assert _sweep(root, tmp_path, *(a.replace("e=", "agent.eval_episodes=") for a in args)) == 0
    assert "eval_episodes=3 agent.eval_episodes=2 agent.eval_episodes=3" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        _sweep(root, tmp_path, "--seeds", "0", "x", "--dry-run")
    assert "--seeds: expected integers (run.seed values), got 'x'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        _sweep(root, tmp_path, "--seeds", "0", "--dry-run", "stray")
    assert "unrecognized arguments: stray" in capsys.readouterr().err


class _StoppingLauncher:
    """Every run 'exits' 130, as ``fastslow run`` does when Ctrl-C stops it."""

    def launch(self, jobs, done) -> None:
        for i, _ in enumerate(jobs):
            done(i, 130, 1.0)


def test_a_run_stopped_by_ctrl_c_is_reported_as_stopped_not_failed(
    root: str, tmp_path: Path
) -> None:
    sweep_dir, points = plan_sweep(_recipe(root), overrides=TINY, seeds=[0], root=tmp_path)
    said: list[str] = []
    run_sweep(_recipe(root), points, _StoppingLauncher(), sweep_dir=sweep_dir, echo=said.append)
    assert any("stopped (exit 130" in line for line in said), said
    assert not any("FAILED" in line for line in said), said
