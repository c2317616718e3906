"""A run killed with SIGKILL and resumed reaches the same metrics as an uninterrupted run.

Each agent runs three times as its own process, as a user would run it: once to the end,
once killed with SIGKILL right after its step-800 checkpoint is on disk (so it dies in
the middle of the next episode's training), and once more with ``--resume`` on the
killed run's directory. Every logged value except wall-clock timings must be equal.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_fast_slow import CHEAP

from fastslow.experiments import read_metrics

AGENTS = {
    "sac": ["agent.kind=sac", "agent.total_steps=1200", "env.shifts=[]"],
    "planner": ["agent.kind=planner", "planner.prior=zero", "agent.total_steps=1200"],
    # the change at 800 (slow) and the switch back at 1400 lie after the kill; an MBCD
    # detector watches (its state, in the env's, resumes too)
    "fast_slow": ["switching.watch=[mbcd]", "switching.mbcd.min_steps=300"],
}
KILL_AFTER = "ckpt-000000800.pt"


def _run(root: str, args: list[str], **kw) -> subprocess.Popen:
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "PYTHONPATH": root}
    return subprocess.Popen(
        [sys.executable, "-m", "fastslow", "run", *args, "--no-progress"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        **kw,
    )


def _metrics(run: Path) -> list[dict]:
    return [
        {k: v for k, v in row.items() if k != "time" and not k.startswith("time/")}
        for row in read_metrics(run)
    ]


@pytest.mark.parametrize("agent", sorted(AGENTS))
def test_sigkill_then_resume_gives_the_uninterrupted_run(
    agent: str, root: str, tmp_path: Path
) -> None:
    recipe = [
        f"{root}/recipes/quickstart_scratch.yaml",
        *CHEAP,
        *AGENTS[agent],
        "checkpoint.every=400",
    ]

    ref = _run(root, [*recipe, f"logging.root_dir={tmp_path}", "logging.run_name=ref"])
    _, err = ref.communicate(timeout=600)
    assert ref.returncode == 0, err

    killed = _run(root, [*recipe, f"logging.root_dir={tmp_path}", "logging.run_name=killed"])
    ckpt = tmp_path / "killed" / "checkpoints" / KILL_AFTER
    deadline = time.monotonic() + 600
    while not ckpt.exists() and killed.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    killed.kill()  # SIGKILL: no handler, no final checkpoint, no status update
    killed.communicate(timeout=60)
    assert killed.returncode == -9
    status = json.loads((tmp_path / "killed" / "run.json").read_text())
    assert status["status"] == "running"  # it died mid-run
    assert ckpt.exists()

    resumed = _run(root, ["--resume", str(tmp_path / "killed")])
    out, err = resumed.communicate(timeout=600)
    assert resumed.returncode == 0, err
    assert "run finished" in out

    want, got = _metrics(tmp_path / "ref"), _metrics(tmp_path / "killed")
    assert [r["step"] for r in got] == [r["step"] for r in want]
    assert got == want
    status = json.loads((tmp_path / "killed" / "run.json").read_text())
    assert status["status"] == "finished"
    assert [r["from_step"] for r in status["resumes"]] == [status["resumes"][0]["from_step"]]
