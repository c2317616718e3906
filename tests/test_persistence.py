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
    from scratch (seed 1, standard-normal evidence but for one bias held two episodes) and
    a run that carries its rows and then shifts one dimension by 8 standard deviations.
    The carried rows are found by their evidence (not by the seed alone: a second
    pretraining of seed 1 with other evidence is not a prefix), the pretraining's false
    alarm is its own and counted once, the shift is flagged at its second episode (500
    steps); ``--rows`` writes one detector-table row per run, once; and the committed
    report is what the script prints today."""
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

    pre = [row("pre/s1", s, [rng.gauss(0, 1) for _ in range(3)]) for s in range(250, 25001, 250)]
    for k in (44, 45):  # a bias that persists two episodes in the pretraining: its false alarm
        pre[k] = row("pre/s1", 250 * (k + 1), [8.0, 0.0, 0.0])
    other = [row("other/s1", s, [rng.gauss(0, 1) for _ in range(3)]) for s in range(250, 5001, 250)]
    after = [
        row("run/s1", s, [rng.gauss(0, 1) - 8.0, rng.gauss(0, 1), rng.gauss(0, 1)])
        for s in range(25250, 27501, 250)
    ]
    run = [{**r, "run": "run/s1"} for r in pre] + after
    assert carried_steps(run, [pre, other]) == 25000 and carried_steps(run, [other]) == 0
    delay, false, steps = replay(PersistenceDetector(), run, 25000, 25000)
    assert (delay, false, steps) == ("500", 0, 0)  # the pretraining's alarm is not the run's
    delay, false, steps = replay(PersistenceDetector(), pre, None, 0)
    assert delay == "-" and steps == 25000 and false == 1

    table = tmp_path / "evidence.csv"
    rows = [{**r, "shift": "none", "change_step": "", "start_step": "0"} for r in pre] + [
        {**r, "shift": "gravity=12.81", "change_step": "25000", "start_step": "25000"} for r in run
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
    assert "25,000: 1 of 1" in out and "false alarms 1 in 25,000 steps" in out, out
    # --rows: one row per run with a live bias row, written once however often it runs
    detector_csv = tmp_path / "detector.csv"
    columns = ["detector", "shift", "seed", "delay_steps", "false_alarms", "stationary_steps"]
    columns += ["change_step", "start_step", "total_steps", "run", "commit"]
    columns += ["warm_transitions", "calibration"]
    live = {"shift": "gravity=12.81", "seed": "1", "delay_steps": "750", "false_alarms": "0"}
    live |= {"stationary_steps": "0", "change_step": "25000", "start_step": "25000"}
    live |= {"total_steps": "27500", "run": "run/s1", "commit": "abc", "warm_transitions": "9"}
    with detector_csv.open("w", newline="") as f:
        w = csv.DictWriter(f, columns)
        w.writeheader()
        w.writerow({**live, "detector": "bias", "calibration": "warm_start"})
    replay_script = [sys.executable, f"{root}/benchmarks/persistence_replay.py"]
    replay_script += ["--evidence", str(table), "--rows", str(detector_csv)]
    for _ in range(2):
        subprocess.run(replay_script, cwd=root, capture_output=True, text=True, check=True)
    with detector_csv.open(newline="") as f:
        written = [r for r in csv.DictReader(f) if r["detector"] == "persistent"]
    assert len(written) == 1, written
    assert written[0]["run"] == "run/s1 (replay)" and written[0]["delay_steps"] == "500"
    assert (written[0]["calibration"], written[0]["warm_transitions"]) == ("continued", "")

    committed = Path(f"{root}/benchmarks/results/persistence-replay-chosen.txt").read_text()
    command = committed.splitlines()[0].removeprefix("# python ").split()
    out = subprocess.run(
        [sys.executable, *command], cwd=root, capture_output=True, text=True, check=True
    ).stdout
    body = [line for line in committed.splitlines() if not line.startswith("#")]
    assert body == [line for line in out.splitlines() if not line.startswith("#")]


@pytest.mark.parametrize(
    "report", ["persistence-replay-heldout.txt", "bias-separation-persistent-heldout.txt"]
)
def test_the_held_out_evidence_reports_are_current(root: str, report: str) -> None:
    """Each report over ``docs/results/data/evidence_heldout.csv`` is what the command on
    its first line prints today: evidence added without regenerating it fails here (as
    ``persistence-combine.txt`` did once, in its own test)."""
    from test_bias import _report_is_current

    committed = Path(f"{root}/benchmarks/results/{report}").read_text()
    command = committed.splitlines()[0].removeprefix("# python ").split()
    evidence = "docs/results/data/evidence_heldout.csv"
    assert command[0].startswith("benchmarks/") and evidence in command, command
    _report_is_current(root, report, command[0].removeprefix("benchmarks/"), *command[1:])


def test_the_recipe_keys_reach_it_and_it_warm_starts(root: str) -> None:
    """``switching.persistent.*`` builds the detector with those settings; a warm start
    replays its reference and lag (35 episodes at the defaults) and leaves it calibrated."""
    import torch
    from tensordict import TensorDict

    from fastslow.config import load_config
    from fastslow.experiments.build import make_detector
    from fastslow.models import GaussianEnsemble
    from fastslow.switching import held_out_transitions, warm_start

    cfg = load_config(
        f"{root}/recipes/paper/fig7_sac_cpu.yaml",
        ["switching.persistent.threshold=3.3", "switching.persistent.calibration_episodes=4"],
    )
    det = make_detector(cfg, "persistent")
    assert isinstance(det, PersistenceDetector)
    assert (det.min_threshold, det.calibration_episodes, det.lag) == (3.3, 4, 5)
    assert PersistenceDetector().warm_episodes(250) == 35
    torch.manual_seed(0)
    det = PersistenceDetector(
        GaussianEnsemble(2, 1, members=2, elites=2, hidden_size=8),
        calibration_episodes=3, lag=1, gate=1e9, min_share=0.0,
    )  # fmt: skip
    n, t = 80, torch.arange(80)
    data = TensorDict(
        {
            "observation": torch.randn(n, 2), "action": torch.randn(n, 1), "collected_at": t,
            "next": {"observation": torch.randn(n, 2), "reward": torch.randn(n, 1),
                     "done": (t % 10 == 9).reshape(n, 1)},
        },
        [n],
    )  # fmt: skip
    done = warm_start(det, held_out_transitions(data, t % 2 == 0), episode_steps=10)
    assert done.episodes == 4 and done.calibrated and det.calibrated, done


def test_combining_the_persistent_evidence_over_dimensions_and_its_report_is_current(
    root: str,
) -> None:
    """``benchmarks/persistence_combine.py``: ``p_d`` is the smaller magnitude where two
    episodes share a sign (0 where not), each combination adds it up as named, and the
    committed report is what the script prints today."""
    import sys

    from test_bias import _report_is_current

    sys.path.insert(0, f"{root}/benchmarks")
    try:
        from persistence_combine import COMBINE, per_dim
    finally:
        sys.path.pop(0)
    p = per_dim([5.0, -3.0, 2.0, 1.0, 0.5], [4.0, -6.0, -2.0, 3.0, 2.0])
    assert p == [4.0, 3.0, 0.0, 1.0, 0.5]
    assert COMBINE["largest"](p) == 4.0 and COMBINE["norm"](p) == pytest.approx(26.25**0.5)
    assert COMBINE["top 2"](p) == 7.0 and COMBINE["top 3"](p) == 8.0 and COMBINE["sum"](p) == 8.5
    out = _report_is_current(root, "persistence-combine.txt", "persistence_combine.py")
    assert out.splitlines()[-5].startswith("largest")
