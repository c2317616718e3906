"""The persistence detector: a bias that keeps its sign flagged, a one-episode spike not."""

from __future__ import annotations

from pathlib import Path

import pytest
from test_watch import _sac_run

from fastslow.switching import PersistenceDetector

#: The learning-agent runs: 1,200 steps of 50-step episodes hold 24, too few for the
#: default reference (30 + 5), so these use 10 + 3.
SMALL = ("switching.persistent.calibration_episodes=10", "switching.persistent.lag=3")


def _calibrated(det: PersistenceDetector, n: int) -> None:
    quiet = [[0.1, 0.0], [-0.1, 0.1], [0.0, -0.1], [0.05, 0.0], [0.0, 0.05]]
    for k in range(n):
        assert not det.update(quiet[k % len(quiet)], share=1.0)


def test_a_spike_never_alarms_and_a_bias_that_keeps_its_sign_does() -> None:
    det = PersistenceDetector(calibration_episodes=5, lag=3, threshold=3.0)
    _calibrated(det, 8)
    assert det.calibrated
    # one-episode spikes, alternating in sign or alone: never two same-signed beyond 3
    for m in ([9.0, 0.0], [-9.0, 0.0], [0.0, 0.0], [0.0, 9.0], [0.0, 0.0]):
        assert not det.update(m, share=1.0)
    det = PersistenceDetector(calibration_episodes=5, lag=3, threshold=3.0)
    _calibrated(det, 8)
    assert not det.update([0.0, -2.0], share=1.0)
    assert det.update([0.0, -2.0], share=1.0)  # -2 is about -25 sd twice: a change
    assert det.alarms == [10] and not det.calibrated  # recalibrating after it
    assert det.statistic == 0.0


def test_the_statistic_is_the_smaller_same_signed_value() -> None:
    """lag 0: each episode is standardised by the 5 before it."""
    import statistics

    def u(m: float, reference: list[float]) -> float:
        return (m - statistics.fmean(reference)) / statistics.stdev(reference)

    det = PersistenceDetector(calibration_episodes=5, lag=0, threshold=100.0)
    seen = [0.1, -0.1, 0.0, 0.05, 0.0]
    for m in seen:
        det.update([m], share=1.0)
    det.update([0.5], share=1.0)  # no previous episode yet
    assert det.statistic == 0.0
    det.update([0.3], share=1.0)
    first, second = u(0.5, seen), u(0.3, [*seen[1:], 0.5])
    assert det.statistic == pytest.approx(min(first, second)) and first > second > 0
    det.update([-0.4], share=1.0)  # the sign flips: nothing persists
    assert det.statistic == 0.0


def test_its_state_survives_a_checkpoint() -> None:
    det = PersistenceDetector(calibration_episodes=5, lag=3, threshold=3.0)
    _calibrated(det, 9)
    det.update([0.0, -2.0], share=1.0)  # the first of two: held in the state
    again = PersistenceDetector(calibration_episodes=5, lag=3, threshold=3.0)
    again.load_state_dict(det.state_dict())
    assert again.get_extra_state() == det.get_extra_state() and again.envs[0].last
    assert again.update([0.0, -2.0], 1.0) and det.update([0.0, -2.0], 1.0)
    assert again.alarms == det.alarms


@pytest.mark.parametrize("shifts", ["[{at_step: 900, gravity: 3.0}]", "[]"], ids=["g3", "none"])
def test_a_learning_agents_novelty_raises_no_alarm_and_a_change_does(
    shifts: str, root: str, tmp_path: Path
) -> None:
    """Model-based SAC learning on the point mass, seed 3 (the surprise detector's false
    alarm inside the agent), the persistence detector watching beside the evidence.
    Measured (seeds 0-5, reference 10 + 3): the change at 900 flagged at 1,000 / 1,000 /
    950 / 1,050 / 1,000 / 1,000 (the bias detector: 1,050-1,100); no alarm over 1,200
    steps without a change — over 2,500 steps false alarms in 2 of 6 seeds (3 at 2,350,
    5 at 2,150; the bias detector 4 of 6). And the offline replay — :meth:`update` on the
    evidence watcher's logged gated means and shares — raises the live alarms."""
    rows = _sac_run(
        root,
        tmp_path,
        "persistent",
        "switching.watch=[persistent, evidence]",
        "run.seed=3",
        f"env.shifts={shifts}",
        *SMALL,
    )
    alarms = [r["watch/persistent/alarm_at"] for r in rows if "watch/persistent/alarm_at" in r]
    if shifts == "[]":
        assert alarms == []
    else:
        assert alarms and 900 < alarms[0] <= 1100, alarms
    replay = PersistenceDetector(calibration_episodes=10, lag=3)
    live, replayed = [], []
    for r in rows:
        if "watch/persistent/alarms" not in r:
            continue
        if r["watch/persistent/alarms"]:
            live.append(r["step"])
        if "watch/evidence/rg0" in r:
            m = [r[f"watch/evidence/rg{d}"] for d in range(3)]
            if replay.update(m, r["watch/evidence/gated"]):
                replayed.append(r["step"])
    assert replayed == live


def test_the_replay_counts_a_carried_pretraining_once_and_its_report_is_current(
    root: str, tmp_path: Path
) -> None:
    """``benchmarks/persistence_replay.py`` on a synthetic evidence table: a pretraining
    from scratch (seed 1, standard-normal evidence) and a run that carries its rows and
    then shifts one dimension by 8 standard deviations. The carried rows are
    found by their evidence (not by the seed alone: a second pretraining of seed 1 with
    other evidence is not a prefix), the pretraining's alarms are its own, the shift is
    flagged at its second episode (500 steps); and the committed report is what the
    script prints today."""
    import csv
    import random
    import subprocess
    import sys

    sys.path.insert(0, f"{root}/benchmarks")
    try:
        from persistence_replay import carried_steps, replay
    finally:
        sys.path.pop(0)
    rng = random.Random(5)

    def row(run: str, step: int, rg: list[float], **extra: str) -> dict:
        base = {"run": run, "seed": "1", "step": str(step), "gated": "1.0"}
        return {**base, **{f"rg{d}": str(v) for d, v in enumerate(rg)}, **extra}

    pre = [row("pre/s1", s, [rng.gauss(0, 1) for _ in range(3)]) for s in range(250, 12501, 250)]
    other = [row("other/s1", s, [rng.gauss(0, 1) for _ in range(3)]) for s in range(250, 5001, 250)]
    after = [
        row("run/s1", s, [rng.gauss(0, 1) - 8.0, rng.gauss(0, 1), rng.gauss(0, 1)])
        for s in range(12750, 15001, 250)
    ]
    run = [{**r, "run": "run/s1"} for r in pre] + after
    assert carried_steps(run, [pre, other]) == 12500 and carried_steps(run, [other]) == 0
    delay, false, steps = replay(PersistenceDetector(), run, 12500, 12500)
    assert (delay, false, steps) == ("500", 0, 0)
    delay, false, steps = replay(PersistenceDetector(), pre, None, 0)
    assert delay == "-" and steps == 12500 and false == 0

    table = tmp_path / "evidence.csv"
    rows = [{**r, "shift": "none", "change_step": "", "start_step": "0"} for r in pre] + [
        {**r, "shift": "gravity=12.81", "change_step": "12500", "start_step": "12500"} for r in run
    ]
    dims = [f"rg{d}" for d in range(3)]
    fields = ["run", "seed", "shift", "step", "gated", *dims, "change_step", "start_step"]
    with table.open("w", newline="") as f:
        w = csv.DictWriter(f, fields)
        w.writeheader()
        w.writerows(rows)
    out = subprocess.run(
        [sys.executable, f"{root}/benchmarks/persistence_replay.py", "--evidence", str(table)],
        cwd=root, capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    assert "12,500: 1 of 1" in out and "false alarms 0 in 12,500 steps" in out, out

    committed = Path(f"{root}/benchmarks/results/persistence-replay-chosen.txt").read_text()
    command = committed.splitlines()[0].removeprefix("# python ").split()
    out = subprocess.run(
        [sys.executable, *command], cwd=root, capture_output=True, text=True, check=True
    ).stdout
    body = [line for line in committed.splitlines() if not line.startswith("#")]
    assert body == [line for line in out.splitlines() if not line.startswith("#")]
