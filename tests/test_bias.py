"""The residual-bias detector: a real shift flagged, novelty while SAC learns not."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest
from test_detector import point_mass_shift_rollout
from test_watch import _sac_run

from fastslow.switching import BiasDetector, PersistenceDetector


@pytest.mark.parametrize("kind", [BiasDetector, PersistenceDetector], ids=["bias", "persistent"])
@pytest.mark.parametrize(("seed", "gravity"), [(0, 3.0), (3, 15.0)])
def test_flags_a_real_shift_on_a_fixed_policy_and_is_quiet_before(
    seed: int, gravity: float, kind: type[BiasDetector]
) -> None:
    """A model fitted to 1,000 random point-mass transitions, then 5,000 random steps with
    gravity changed at 4,000. Measured with today's defaults (seeds 0-3, g = 3, 15, 3, 15;
    benchmarks/results/bias-pointmass-v2.txt): flagged at 4,100 / 4,100 / 4,100 / 4,300,
    nothing before (with drift 1, clip 5: 4,150 / 4,150 / 4,150 / 4,250; MBCD there: 309,
    856, 167 steps after, and missed once); the persistence detector at its defaults the
    same (benchmarks/results/persistence-pointmass.txt). Seed 3 measured on the old bound
    (4,300), so the bound is two more 50-step episodes: float paths differ between CPUs."""
    td = point_mass_shift_rollout(lambda m: kind(m), seed, gravity)
    flags = (td["next", "change"].reshape(-1).nonzero().flatten() + 1).tolist()
    assert flags, "the shift was never flagged"
    assert 4000 < flags[0] <= 4400, flags


@pytest.mark.parametrize("shifts", ["[{at_step: 900, gravity: 3.0}]", "[]"], ids=["g3", "none"])
def test_a_learning_agents_novelty_raises_no_alarm_and_a_change_does(
    shifts: str, root: str, tmp_path: Path
) -> None:
    """Model-based SAC learning on the point mass, the bias detector watching. Seed 3:
    where the surprise detector raised its false alarm inside the agent and MBCD missed
    the change. Measured with today's defaults (seeds 0-5,
    benchmarks/results/bias-pointmass-v2.txt): the change at 900 flagged at 1,100 / 1,050 /
    1,050 / 1,050 / 1,100 / missed; with no change no alarm in any seed over 1,200 steps —
    but over 2,500 steps false alarms in 3 of 6 (docs/fast_slow.md); MBCD flagged at 905 /
    963 / 1,015 / missed / 906 / 949."""
    rows = _sac_run(
        root, tmp_path, "bias", "switching.watch=[bias]", "run.seed=3", f"env.shifts={shifts}"
    )
    alarms = [r["watch/bias/alarm_at"] for r in rows if "watch/bias/alarm_at" in r]
    if shifts == "[]":
        assert alarms == []
    else:
        assert alarms and 900 < alarms[0] <= 1100, alarms


def test_its_state_survives_a_checkpoint() -> None:
    det = BiasDetector(calibration_episodes=3, lag=0, min_threshold=5.0)
    for m in ([0.1, 0.0], [-0.1, 0.1], [0.0, -0.1], [0.5, 0.0]):
        det.update(m, share=1.0)
    again = BiasDetector(calibration_episodes=3, lag=0, min_threshold=5.0)
    again.load_state_dict(det.state_dict())
    assert again.get_extra_state() == det.get_extra_state() and again.calibrated
    assert [again.update([2.0, 0.0], 1.0) for _ in range(3)] == [
        det.update([2.0, 0.0], 1.0) for _ in range(3)
    ]
    assert det.alarms and again.alarms == det.alarms
    assert not det.update([9.0, 9.0], share=0.2)  # too few known transitions: no evidence


def test_the_reference_leaves_out_the_newest_lag_episodes() -> None:
    """calibration 3, lag 1: the 5th episode is standardised by episodes 1-3; the 4th
    (an outlier here) stays out of the reference, so it cannot hide the 5th's bias."""
    det = BiasDetector(calibration_episodes=3, lag=1, drift=0.0, clip=100.0)
    for m in ([0.1], [-0.1], [0.0], [50.0]):
        assert not det.update(m, share=1.0)
    assert det.statistic == 0.0 and det.calibrated
    det.update([1.0], share=1.0)
    assert det.statistic == pytest.approx(10.0)  # (1.0 - 0.0) / 0.1: episodes 1-3 only


def test_the_grid_replays_the_committed_evidence_as_the_offline_replay_did(root: str) -> None:
    """``benchmarks/bias_grid.py`` on ``docs/results/data/evidence_cpu.csv``: seeds 2-5
    from scratch (4 and 5 are held out: kept after the defaults were chosen), then seed 2
    into g = 12.81 and 6.81 (Fig. 6), 12.81, 14.81, 4.81 and 6.81 (Fig. 7) and seed 3 into
    4.81, the detector watching throughout. The defaults of before
    (drift 1, clip 5) give the false alarms at 13,250 (seed 2) and 26,250 (seed 3) and the
    delays 1,000 (12.81) and 750 (6.81) of ``benchmarks/results/bias-replay-cpu.txt``;
    today's (drift 2, clip 9) no false alarm on seeds 2-4, one on seed 5, a miss at 12.81
    and 500 elsewhere (``benchmarks/results/bias-grid-cpu.txt``). Each result is checked
    by run name, so rows added to the evidence later do not shift them."""
    run = subprocess.run(
        [sys.executable, f"{root}/benchmarks/bias_grid.py", "--no-warm", "--null", "240",
         "--grid", "1,5,10", "2,9,10"],
        capture_output=True, text=True, cwd=root,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    out = run.stdout.splitlines()
    names = {  # group -> the runs in the order the report lists them
        line.split(",", 1)[0][2:]: line.split(": ", 1)[1].split(", ")
        for line in out
        if line.startswith("# ") and ", in this order: " in line
    }
    results = [line.split(" | ") for line in out if line.startswith("drift")]
    old, new = (
        {
            group: dict(zip(names[group], ast.literal_eval(part[part.index("[") :]), strict=True))
            for part in parts
            for group in ("scratch", "continued")
            if "[" in part and part[: part.index("[")].strip().removesuffix(" FA") == group
        }
        for parts in results
    )
    scratch = ["fig5_sac_cpu/s2", "fig5_sac_cpu/s3"]
    assert [old["scratch"][r] for r in scratch] == [1, 1]
    assert [new["scratch"][r] for r in scratch] == [0, 0]
    # held-out seeds 4 and 5, kept after the defaults changed: 1 false alarm each before;
    # seed 4 none now, seed 5 still 1 (the #18 goal is missed there)
    assert [old["scratch"][f"fig5_sac_cpu/s{s}"] for s in (4, 5)] == [1, 1]
    assert [new["scratch"][f"fig5_sac_cpu/s{s}"] for s in (4, 5)] == [0, 1]
    fig6 = ["fig6_sac_cpu/gravity=12.81-s2", "fig6_sac_cpu/gravity=6.81-s2"]
    assert [old["continued"][r] for r in fig6] == ["1000(+1 FA)", "750(+1 FA)"]
    assert [new["continued"][r] for r in fig6] == ["miss", "500"]
    fig7 = [f"fig7_sac_cpu/gravity={g}-s2" for g in ("12.81", "14.81", "4.81", "6.81")]
    assert [new["continued"][r] for r in fig7] == ["miss", "500", "500", "500"]
    assert new["continued"]["fig7_sac_cpu/gravity=4.81-s3"] == "500"
    # held out too: seed 2's body-mass and friction runs, replayed as continued detectors
    assert [new["continued"][f"fig7_sac_{k}/s2"] for k in ("mass", "friction")] == ["1000", "miss"]
    default = BiasDetector()
    assert (default.drift, default.clip, default.min_threshold) == (2.0, 9.0, 10.0)


def test_the_grid_sorts_runs_by_their_change_and_start(root: str) -> None:
    """``bias_grid.groups``: each run lands where its change and start steps put it,
    rows without those columns as the protocol of then (change 30,000, start there)."""
    sys.path.insert(0, f"{root}/benchmarks")
    try:
        from bias_grid import groups
    finally:
        sys.path.pop(0)

    def rows(shift: str, steps: range, change: str | None, start: str | None) -> list[dict]:
        extra = {} if change is None else {"change_step": change, "start_step": start}
        return [{"shift": shift, "step": str(s), **extra} for s in steps]

    g = groups({
        "scratch": rows("none", range(5250, 30001, 250), "", "0"),
        "scratch_shift": rows("gravity=4.81", range(5250, 20001, 250), "15000", "0"),
        # detector_shift_cpu.yaml: from its own first stage's checkpoint at 15,000, the
        # evidence carried; no kept model to warm-start on, so continued only
        "staged_shift": rows("gravity=4.81", range(5250, 20001, 250), "15000", "15000"),
        "warm_only": rows("gravity=6.81", range(30250, 35001, 250), None, None),
        "carried": rows("gravity=6.81", range(5250, 35001, 250), None, None),
        "cont_stationary": rows("none", range(5250, 50001, 250), "", "30000"),
        "warm_stationary": rows("none", range(30250, 50001, 250), "", "30000"),
        "old_scratch": rows("none", range(5250, 30001, 250), None, None),
    })  # fmt: skip
    assert set(g["scratch"]) == {"scratch", "old_scratch"}
    assert set(g["continued"]) == {"scratch_shift", "staged_shift", "carried"}
    assert g["continued"]["scratch_shift"][0] == 15000 and g["continued"]["carried"][0] == 30000
    assert set(g["warm"]) == {"warm_only", "carried"}  # never a run from scratch
    assert int(g["warm"]["carried"][1][0]["step"]) == 30250  # from its start on
    assert set(g["continued stationary"]) == {"cont_stationary"}
    assert set(g["warm stationary"]) == {"warm_stationary"}
    with pytest.raises(SystemExit, match="starts at step 15000"):  # nothing to replay it on
        groups({"orphan": rows("none", range(15250, 20001, 250), "", "15000")})
    with pytest.raises(SystemExit, match="start at step 15000"):  # changed, nothing before
        groups({"orphan": rows("gravity=4.81", range(15250, 20001, 250), "15000", "15000")})


def test_evidence_dims_names_the_dimension_a_change_moves(root: str) -> None:
    """``benchmarks/evidence_dims.py``: the shifted dimension ranked first, its ``u`` the
    detector's (sample spread of the 10 scored episodes before the newest 5), episodes
    below the gated share not scored, the alarm where ``BiasDetector`` raises it, and the
    committed report what the script prints today."""
    import random
    import statistics

    sys.path.insert(0, f"{root}/benchmarks")
    try:
        from evidence_dims import report
    finally:
        sys.path.pop(0)
    rng = random.Random(0)
    rows = []
    for step in range(250, 10001, 250):
        rg = [rng.gauss(0.0, 1.0) for _ in range(18)]
        if step > 7500:
            rg[14] += 6.0  # v_fthigh, the front thigh's angular velocity
        rows.append({"step": str(step), "change_step": "7500", "gated": "1.0",
                     **{f"rg{d}": str(v) for d, v in enumerate(rg)}})  # fmt: skip
    rows[30].update(gated="0.2", rg14="-100.0")  # the first episode after: not scored
    lines = report("toy", rows, episodes=6)
    det, alarm = BiasDetector(), None
    scored = [r for r in rows if float(r["gated"]) >= 0.5]
    for k, r in enumerate(scored):
        if det.update([float(r[f"rg{d}"]) for d in range(18)], 1.0) and alarm is None:
            alarm = k - 29  # scored[29] is the last episode before the change
    assert lines[0].startswith(f"toy (change at 7500; threshold 10.0; alarm at episode {alarm};")
    assert lines[1].split(":")[0].strip() == "v_fthigh"
    u = [float(v) for v in lines[1].split("u = ")[1].split("; CUSUM")[0].split(", ")]
    ref = [float(r["rg14"]) for r in scored[30 - 15 : 30 - 5]]
    expected = (float(scored[30]["rg14"]) - statistics.fmean(ref)) / statistics.stdev(ref)
    assert u[0] == pytest.approx(expected, abs=0.051) and len(u) == alarm
    assert report("no change", [{**r, "change_step": "", "shift": "none"} for r in rows], 4) == []

    out = subprocess.run(
        [sys.executable, f"{root}/benchmarks/evidence_dims.py"],
        cwd=root, capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    committed = Path(f"{root}/benchmarks/results/evidence-dims-cpu.txt").read_text()

    def body(text: str) -> list[str]:
        return [line for line in text.splitlines() if not line.startswith("#")]

    assert body(committed) == body(out) and len(body(out)) > 40


def test_evidence_energy_is_the_detectors_u_summed_and_the_report_is_current(root: str) -> None:
    """``benchmarks/evidence_energy.py``: each episode's energy is the sum over the 18
    dimensions of the detector's standardised residual squared, on the detector's own
    sliding reference (the 10 scored episodes before the newest 5, episodes below the
    gated share skipped), the ratio of a window to the largest of the windows before it,
    a change that moves three dimensions by 4 standard deviations lifted above every
    stationary ratio, and the committed report what the script prints today."""
    import random
    import statistics

    sys.path.insert(0, f"{root}/benchmarks")
    try:
        from evidence_energy import energies, ratios
    finally:
        sys.path.pop(0)
    rng = random.Random(1)
    rows = []
    for step in range(250, 15001, 250):
        rg = [rng.gauss(0.0, 1.0) for _ in range(18)]
        if step > 12500:
            for d in (13, 14, 15):  # three joint velocities, a few standard deviations each
                rg[d] += 4.0
        residuals = {f"rg{d}": str(v) for d, v in enumerate(rg)}
        rows.append({"step": str(step), "gated": "1.0", **residuals})
    rows[3].update(gated="0.2")  # below the gated share: not scored, not in any reference
    series = energies(rows)
    scored = [[float(r[f"rg{d}"]) for d in range(18)] for r in rows if r["gated"] == "1.0"]
    assert len(series) == len(scored) - 15
    for k in (0, 7, 30):  # the reference slides: scored episodes k .. k+9 for episode k+15
        ref = scored[k : k + 10]
        u = [
            (scored[k + 15][d] - statistics.fmean(c[d] for c in ref))
            / statistics.stdev(c[d] for c in ref)
            for d in range(18)
        ]
        assert series[k][1] == pytest.approx(sum(v * v for v in u))
    # window means 1, 1.5, 2, 3, 4: each over the larger of the two before it
    assert ratios([1, 1, 2, 2, 4, 4], 2, 2) == pytest.approx([2 / 1.5, 3 / 2, 4 / 3])
    before = [e for s, e in series if s <= 12500]
    after = [e for s, e in series if s > 12500][:4]
    stationary = ratios(before, 4, 20)
    recent = max(
        statistics.fmean(before[k : k + 4]) for k in range(len(before) - 23, len(before) - 3)
    )
    assert statistics.fmean(after) / recent > max(stationary)

    out = _report_is_current(root, "evidence-energy-cpu.txt", "evidence_energy.py")
    assert "friction=0.5: 5 runs" in out


def test_bias_separation_sums_two_episodes_u_per_dimension_and_the_report_is_current(
    root: str,
) -> None:
    """``benchmarks/bias_separation.py``: ``T`` of two consecutive scored episodes is the
    largest over the dimensions of ``|u1_d + u2_d|`` with the detector's own ``u`` (or,
    ``persistent``, of the smaller of the two where they have the same sign); a
    change that moves one dimension by 8 standard deviations per episode stands above
    every stationary window of its run's noise; and the committed report is what the
    script prints today."""
    import random

    sys.path.insert(0, f"{root}/benchmarks")
    try:
        from bias_separation import two_episode
        from evidence_energy import standardised
    finally:
        sys.path.pop(0)
    u1, u2, u3 = [0.5, -2.0, 1.0], [0.5, -1.5, -3.0], [0.0, 0.0, 0.0]
    series3 = [(250, u1), (500, u2), (750, u3)]
    assert two_episode(series3) == [(500, 3.5), (750, 3.0)]
    # persistent: the smaller magnitude where both have the same sign (-2.0, -1.5 -> 1.5)
    assert two_episode(series3, "persistent") == [(500, 1.5), (750, 0.0)]
    rng = random.Random(3)
    rows = []
    for step in range(250, 12501, 250):
        rg = [rng.gauss(0.0, 1.0) for _ in range(18)]
        if step > 10000:
            rg[9] -= 8.0  # the vertical velocity, the way a heavier gravity moves it
        rows.append(
            {"step": str(step), "gated": "1.0", **{f"rg{d}": str(v) for d, v in enumerate(rg)}}
        )
    series = standardised(rows)
    before = [(s, u) for s, u in series if s <= 10000]
    after = [(s, u) for s, u in series if s > 10000][:2]
    for statistic in ("sum", "persistent"):
        stationary = max(t for _, t in two_episode(before, statistic))
        assert stationary < two_episode(after, statistic)[0][1]

    out = _report_is_current(root, "bias-separation-cpu.txt", "bias_separation.py")
    assert "change at 30,000, gravity: 40 runs" in out
    persistent = ("bias_separation.py", "--statistic", "persistent")
    _report_is_current(root, "bias-separation-persistent-cpu.txt", *persistent)


def _report_is_current(root: str, report: str, *args: str) -> str:
    """Run ``benchmarks/<args>``; assert its output is the committed report but ``#`` lines."""
    out = subprocess.run(
        [sys.executable, f"{root}/benchmarks/{args[0]}", *args[1:]],
        cwd=root, capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    committed = Path(f"{root}/benchmarks/results/{report}").read_text()
    body = [line for line in committed.splitlines() if not line.startswith("#")]
    assert body == [line for line in out.splitlines() if not line.startswith("#")]
    return out
