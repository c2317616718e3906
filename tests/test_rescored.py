"""The re-scored persistence detector: one model scores the pair and its reference."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from tensordict import TensorDict
from test_detector import point_mass_shift_rollout
from test_watch import _sac_run

from fastslow.models import GaussianEnsemble
from fastslow.switching import RescoredDetector
from fastslow.switching.evidence import residual_evidence
from fastslow.switching.warm import _replay

#: The learning-agent runs: 1,200 steps of 50-step episodes hold 24, too few for the
#: default reference (30 + the pair + 20 calibrating decisions after the first fit at
#: 200), so these use 6 (at least 4) and 2.
SMALL = (
    "switching.rescored.calibration_episodes=6",
    "switching.rescored.min_reference=4",
    "switching.rescored.calibration_decisions=2",
)


#: A small reference and the fixed threshold alone (no calibrating decisions).
FIXED = {"calibration_episodes": 5, "min_reference": 3, "gate": 1e9, "calibration_decisions": 0}


def _episodes(
    n: int, steps: int = 10, shift: float = 0.0, seed: int = 0, at: float = 0.0
) -> TensorDict:
    """``n`` episodes of a 2-d system: ``s' = s + 0.1 a + shift`` plus noise; states
    drawn around ``at`` (the model is fitted around 0)."""
    g = torch.Generator().manual_seed(seed)
    t = n * steps
    obs, act = torch.randn(t, 2, generator=g) + at, torch.randn(t, 1, generator=g)
    nxt = obs + 0.1 * act + shift + 0.01 * torch.randn(t, 2, generator=g)
    return TensorDict(
        {
            "observation": obs, "action": act, "episode": torch.arange(t) // steps,
            "next": {"observation": nxt, "reward": torch.zeros(t, 1),
                     "done": (torch.arange(t) % steps == steps - 1).reshape(t, 1)},
        },
        [t],
    )  # fmt: skip


def _fitted() -> GaussianEnsemble:
    from fastslow.models import EnsembleTrainer

    torch.manual_seed(0)
    model = GaussianEnsemble(2, 1, members=3, elites=2, hidden_size=16)
    EnsembleTrainer(model, max_epochs=30).fit(
        _episodes(40, seed=1), generator=torch.Generator().manual_seed(0)
    )
    return model


@pytest.mark.parametrize(("seed", "gravity"), [(0, 3.0), (2, 15.0)])
def test_flags_a_real_shift_on_a_fixed_policy_and_is_quiet_before(
    seed: int, gravity: float
) -> None:
    """A model fitted to 1,000 random point-mass transitions, then 5,000 random steps with
    gravity changed at 4,000. Measured at the defaults (seeds 0-3, g = 3, 15, 3, 15; the
    same without the calibrating decisions, whose threshold stays at 4 here):
    flagged at 4,100 (the change's second episode) in seeds 0, 1, 2; seed 3 missed (its
    statistic 3.4 there against 4, 3.2 with a 20-episode reference; the persistence
    detector's 3.3, which flags it at 4,300); nothing before in any (largest statistic
    1.2-2.3)."""
    td = point_mass_shift_rollout(lambda m: RescoredDetector(m), seed, gravity)
    flags = (td["next", "change"].reshape(-1).nonzero().flatten() + 1).tolist()
    assert flags == [4100], flags


def _refit(model: GaussianEnsemble, k: int) -> None:
    """Stand-in for a refit between episodes: every weight moves, differently each time."""
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.05 * (k + 1))


def _gated_means(weights: dict, data: TensorDict, episodes: range) -> list[torch.Tensor]:
    twin = GaussianEnsemble(2, 1, members=3, elites=2, hidden_size=16)
    twin.load_state_dict(weights)
    out = []
    for k in episodes:
        ep = data[10 * k : 10 * (k + 1)]
        r, _ = residual_evidence(
            twin, ep["observation"], ep["action"], ep["next", "observation"], ep["next", "reward"]
        )
        out.append(r.double().mean(0))
    return out


def _expected(means: list[torch.Tensor]) -> float:
    ref = torch.stack(means[:-2])
    u = [(m - ref.mean(0)) / ref.std(0) for m in means[-2:]]
    return float(torch.where(u[0] * u[1] > 0, torch.minimum(u[0].abs(), u[1].abs()), 0.0).max())


def test_the_pair_and_its_reference_are_scored_by_the_model_of_the_pairs_start() -> None:
    """The live model moves before every episode (a refit): the decision at the end of
    episode 6 reads the copy taken when episode 5 began, for the pair 5, 6 and the
    reference 0-4, and equals that model's standardised gated means."""
    model = _fitted()
    det = RescoredDetector(model, **FIXED)
    data = torch.cat([_episodes(6, seed=2), _episodes(1, shift=0.05, seed=3)])
    starts = []
    for k in range(7):
        _refit(model, k)
        starts.append({n: v.clone() for n, v in model.state_dict().items()})
        _replay(det, data[10 * k : 10 * (k + 1)])
    assert det.decisions == 1
    expected = _expected(_gated_means(starts[5], data, range(7)))
    assert det.envs[0].last_decision == pytest.approx(expected, rel=1e-5)
    for other in (starts[4], starts[6]):  # the neighbours' copies would read otherwise
        assert _expected(_gated_means(other, data, range(7))) != pytest.approx(expected)


def test_a_shift_is_flagged_on_its_second_episode_and_then_it_recalibrates() -> None:
    model = _fitted()
    det = RescoredDetector(model, **FIXED)
    _replay(det, _episodes(8, seed=2))
    assert det.calibrated and det.alarms == []
    flags = []
    for k in range(2):
        _replay(det, _episodes(1, shift=0.3, seed=10 + k))
        flags.append(list(det.alarms))
    assert flags == [[], [10]]  # its 10th recorded episode, the shift's second
    assert not det.calibrated and det.statistic == 0.0 and det.envs[0].last_decision > 4


def test_the_support_gate_leaves_a_pair_in_unvisited_states_undecided() -> None:
    """The dynamics unchanged, but the pair's states are drawn around 6 spreads from
    where the reference (and the model's data) lie, and the novelty gate is off: the
    model's error there persists over the pair and reads as a change (an alarm at the
    pair's second episode). With the support gate none of the pair's transitions is
    inside the support (share 0), so neither pair holding a novel episode is decided (the
    seed-27 case, a cheetah on its back). A real shift inside the support is flagged with
    it (share above 0.9)."""
    model = _fitted()
    seen = {}
    for q in (None, 0.99):
        det = RescoredDetector(model, **FIXED, support_quantile=q)
        _replay(det, _episodes(8, seed=2))
        before = det.decisions
        _replay(det, _episodes(2, at=6.0, seed=7))
        seen[q] = (det.alarms, det.decisions - before, det.envs[0].support)
    assert seen[None][0] == [10] and seen[None][2] is None  # no gate: no share
    alarms, decided, support = seen[0.99]
    assert alarms == [] and decided == 0 and support == 0.0  # neither pair decided
    det = RescoredDetector(model, **FIXED, support_quantile=0.99)
    _replay(det, _episodes(8, seed=2))
    _replay(det, _episodes(1, shift=0.3, seed=10))
    assert det.alarms == [] and det.envs[0].support > 0.9
    _replay(det, _episodes(1, shift=0.3, seed=11))
    assert det.alarms == [10] and det.envs[0].support is None  # forgotten after it


@pytest.mark.parametrize("stride", [1, 2])
def test_the_steady_support_leaves_states_few_reference_episodes_visited_undecided(
    stride: int,
) -> None:
    """Two of the five reference episodes visit a region 6 spreads from the rest (as four
    of seed 31's thirty spent part of their steps on the cheetah's back), where the pair
    then shows a bias the reference's visits there did not (that region's evidence: in
    sample for the reference, out of sample for the pair). With the support gate alone
    (``support_episodes`` 1) and 2 the pair is inside the support and read as a change;
    with 3 its states are visited steadily by too few reference episodes, so it is not
    decided -- and a real shift where every reference episode goes is still flagged.

    Its one decision at 3 is the pair (far, near) at the 7th episode, against a reference
    with one far episode: that lone episode's distances to the others set the gate's
    radius (its 0.99 quantile), wide enough that the far episode reads 70 % inside. The
    radius is the reference's own spread between episodes, so a mode only one of them
    visited widens it; the steady support counts episodes within that radius, it does not
    narrow it."""
    model = _fitted()

    def run(m: int, kinds: str) -> RescoredDetector:
        det = RescoredDetector(
            model, **FIXED, support_quantile=0.99, support_stride=stride, support_episodes=m
        )
        for i, k in enumerate(kinds):  # n: near 0, f: far, F: far and biased, S: biased
            at, shift = (6.0 if k in "fF" else 0.0), (0.3 if k in "FS" else 0.0)
            _replay(det, _episodes(1, seed=20 + i, at=at, shift=shift))
        return det

    for m in (1, 2):
        assert run(m, "nnnfnfnFF").alarms == [9]
    det = run(3, "nnnfnfnFF")
    assert det.alarms == [] and det.decisions == 1 and det.envs[0].support == 0.0
    assert run(3, "nnnfnfnSS").alarms == [9]
    for bad in (0, FIXED["calibration_episodes"] + 1):
        with pytest.raises(ValueError, match="support_episodes"):
            RescoredDetector(**{**FIXED, "support_quantile": 0.99, "support_episodes": bad})
    with pytest.raises(ValueError, match="support gate"):  # nothing to count without it
        RescoredDetector(**{**FIXED, "support_episodes": 3})


def _visiting(n: int, far_share: float, seed: int, shift: float = 0.0) -> TensorDict:
    """``n`` episodes of a world whose dynamics the model gets wrong by state: ``s' = s +
    0.1 a + 0.3 tanh(s) + shift`` (the model was fitted without the tanh term), the last
    ``far_share`` of each episode's states drawn around +3, the rest around -3."""
    at = torch.where(torch.arange(n * 10).reshape(-1, 1) % 10 >= 10 * (1 - far_share), 3.0, -3.0)
    td = _episodes(n, shift=shift, seed=seed, at=at)  # type: ignore[arg-type]
    td["next", "observation"] += 0.3 * torch.tanh(td["observation"])
    return td


def test_matched_residuals_tell_a_policy_visiting_other_states_from_a_change() -> None:
    """The world is stationary, but the model's error depends on the state (+2.7 where
    the states lie around +3, -2.9 around -3, in its standardised units). The reference
    visits both regions (30 % of each episode around +3); the pair then visits only +3,
    inside the reference's states, as a policy that begins to run does (seed 2's false
    alarm at 29,750). The plain gated mean reads that as a change (an alarm, statistic
    above 10); matched with each transition's 5 nearest reference transitions it stays
    below 2 -- and a real shift on the reference's own mix of states is flagged by it."""
    model = _fitted()
    out = {}
    for k in (None, 5):
        det = RescoredDetector(model, **FIXED, match_neighbours=k, match_stride=1)
        _replay(det, _visiting(8, 0.3, seed=2))
        assert det.alarms == []
        stats = []
        for j in range(2):
            _replay(det, _visiting(1, 1.0, seed=7 + j))
            stats.append(det.envs[0].last_decision)
        out[k] = (det.alarms, max(stats))
    assert out[None][0] == [10] and out[None][1] > 10, out
    assert out[5][0] == [] and out[5][1] < 2, out
    det = RescoredDetector(model, **FIXED, match_neighbours=5, match_stride=1)
    _replay(det, _visiting(8, 0.3, seed=2))
    _replay(det, _visiting(2, 0.3, seed=10, shift=0.3))
    assert det.alarms == [10] and det.envs[0].last_decision > 10


def test_matched_residuals_reject_bad_settings() -> None:
    for kw in ({"match_neighbours": 0}, {"match_stride": 0}):
        with pytest.raises(ValueError, match=next(iter(kw))):
            RescoredDetector(**kw)


def test_its_first_decisions_calibrate_an_adaptive_threshold() -> None:
    """calibration_decisions 3, margin 1.5: a shift inside the first three decisions
    raises no alarm and lifts the threshold to 1.5 x its statistic; after them a
    stationary run keeps the floor (4) and a shift is flagged."""
    model = _fitted()
    kw = {"calibration_episodes": 5, "min_reference": 3, "gate": 1e9}
    det = RescoredDetector(model, calibration_decisions=3, margin=1.5, **kw)
    _replay(det, torch.cat([_episodes(6, seed=2), _episodes(2, shift=0.3, seed=5)]))
    c = det.envs[0]
    assert det.decisions == 2 and det.alarms == [] and c.last_decision > 4  # calibrating
    _replay(det, _episodes(1, shift=0.3, seed=7))
    assert det.alarms == [] and c.threshold == pytest.approx(1.5 * max(c.recent[:2]))
    det = RescoredDetector(model, calibration_decisions=3, margin=1.5, **kw)
    _replay(det, _episodes(10, seed=2))
    assert det.decisions == 4 and max(det.envs[0].recent) < 4 / 1.5
    assert det.envs[0].threshold == 4.0  # the floor
    for k in range(2):
        _replay(det, _episodes(1, shift=0.3, seed=10 + k))
    assert det.alarms == [12] and det.envs[0].recent == []  # forgotten with the episodes


def _steps(det: RescoredDetector, rows: TensorDict) -> None:
    """Step ``det`` through ``rows`` as an env would: a reset after each episode's end."""
    for i in range(len(rows)):
        row = rows[i]
        td = TensorDict({"observation": row["observation"], "action": row["action"]}, [])
        det._step(td, row["next"])
        if bool(row["next", "done"]):
            det._reset(None, TensorDict({}, []))


def test_its_state_survives_a_checkpoint_mid_episode() -> None:
    model = _fitted()
    det = RescoredDetector(model, **FIXED)
    data = torch.cat([_episodes(8, seed=2), _episodes(2, shift=0.3, seed=5)])
    _steps(det, data[:85])  # half-way through the shift's first episode
    again = RescoredDetector(model, **FIXED)
    again.load_state_dict(det.state_dict())
    assert len(again.envs[0].current) == 5 and again.envs[0].pending_weights is not None
    for d in (det, again):
        _steps(d, data[85:])
    assert det.alarms == again.alarms == [10]
    assert det.envs[0].last_decision == again.envs[0].last_decision > 4


def test_a_resume_restarts_the_half_episode_and_decides_as_without_it() -> None:
    """A checkpoint half-way through episode 7, then (as a resumed run does) a reset and
    episode 7 from its start: the pair 6, 7 is still scored by the copy of episode 6's
    start, not by the restarted episode's."""
    data = torch.cat([_episodes(7, seed=2), _episodes(1, shift=0.3, seed=5)])
    model = _fitted()
    plain = RescoredDetector(model, **FIXED)
    for k in range(8):
        _refit(model, k)
        _steps(plain, data[10 * k : 10 * (k + 1)])
    model = _fitted()
    det = RescoredDetector(model, **FIXED)
    for k in range(8):
        _refit(model, k)
        _steps(det, data[10 * k : 10 * k + (5 if k == 7 else 10)])
    resumed = RescoredDetector(model, **FIXED)
    resumed.load_state_dict(det.state_dict())
    resumed._reset(None, TensorDict({}, []))  # the restored run restarts the episode
    _steps(resumed, data[70:80])
    assert resumed.decisions == plain.decisions == 2
    assert resumed.envs[0].last_decision == pytest.approx(plain.envs[0].last_decision)
    assert resumed.alarms == plain.alarms


@pytest.mark.parametrize("calibration_decisions", [0, 2])
def test_the_logged_state_is_what_its_next_decision_uses(calibration_decisions: int) -> None:
    """Before each episode's end, summary()'s threshold and calibrating are the threshold
    the decision at that end uses and whether it could alarm; stationary episodes, then
    shifted ones (alarms, forgetting, calibrating again)."""
    model = _fitted()
    kw = {"calibration_episodes": 3, "min_reference": 2, "gate": 1e9, "threshold": 0.3}
    det = RescoredDetector(model, calibration_decisions=calibration_decisions, **kw)
    data = torch.cat([_episodes(8, seed=2), _episodes(22, shift=0.3, seed=5)])
    checked = 0
    for k in range(30):
        _steps(det, data[10 * k : 10 * k + 9])
        logged, before = det.summary(TensorDict({}, []), "w"), det.decisions
        could = logged["w/calibrating"] == 0.0
        _steps(det, data[10 * k + 9 : 10 * k + 10])
        if det.decisions > before:  # decided at this end
            checked += 1
            c = det.envs[0]
            assert c.threshold == pytest.approx(logged["w/threshold"])
            alarmed = bool(c.alarms) and c.alarms[-1] == c.seen
            assert alarmed == (could and c.last_decision > c.threshold)
    assert checked >= 6 and len(det.alarms) >= 2


def test_a_warm_start_replays_its_calibrating_decisions_too() -> None:
    from fastslow.switching import held_out_transitions, warm_start

    model = _fitted()
    det = RescoredDetector(model, **{**FIXED, "calibration_decisions": 2})
    assert det.warm_episodes(10) == 9  # 5 + the pair + 2
    data = _episodes(12, seed=2)
    data.set("collected_at", torch.arange(len(data)))
    done = warm_start(det, held_out_transitions(data, torch.ones(len(data), dtype=torch.bool)), 10)
    assert done.episodes == 9 and done.calibrated and det.calibrated
    assert det.decisions == 3 and len(det.envs[0].recent) == 2 and det.alarms == []


@pytest.mark.parametrize(
    ("shifts", "seed", "matched"),
    [
        ("[{at_step: 900, gravity: 3.0}]", 0, False),
        ("[]", 3, False),
        ("[{at_step: 900, gravity: 3.0}]", 0, True),
        ("[]", 3, True),
    ],
    ids=["g3", "none", "g3-matched", "none-matched"],
)
def test_a_learning_agents_novelty_raises_no_alarm_and_a_change_does(
    shifts: str, seed: int, matched: bool, root: str, tmp_path: Path
) -> None:
    """Model-based SAC learning on the point mass, the detector watching (reference 6, 2
    calibrating decisions). Measured (seeds 0-3; the same with none calibrating): the
    change at 900 flagged at 1,000 (its second episode) in seeds 0-2, missed in 3; with
    no change no alarm in any over 1,200 steps. Seed 3 without a change is where the
    surprise detector raised its false alarm. With matched residuals (10 neighbours) the
    same (measured: seed 0's change at 1,000 with statistic 26.7, at most 1.6 before it;
    seed 3 at most 1.6)."""
    rows = _sac_run(
        root,
        tmp_path,
        "rescored",
        "switching.watch=[rescored]",
        f"run.seed={seed}",
        f"env.shifts={shifts}",
        *SMALL,
        *(["switching.rescored.match_neighbours=10"] if matched else []),
    )
    alarms = [r["watch/rescored/alarm_at"] for r in rows if "watch/rescored/alarm_at" in r]
    decided = [r for r in rows if r.get("watch/rescored/score", 0.0) > 0]
    assert decided, "it never decided"
    assert alarms == ([] if shifts == "[]" else [1000]), alarms
    # its adaptive state, logged per episode: the next decision's threshold is the floor
    # or 1.5 x the largest of the (2) decided statistics since the last alarm
    recent: list[float] = []
    done = 0.0
    logged = [r for r in rows if "watch/rescored/decisions" in r]
    assert logged and logged[-1]["watch/rescored/decisions"] >= len(decided)
    for r in logged:
        if r["watch/rescored/decisions"] > done:
            done, recent = r["watch/rescored/decisions"], [*recent, r["watch/rescored/score"]][-2:]
        if "watch/rescored/alarm_at" in r:
            recent = []
        bar = max(4.0, 1.5 * max(recent, default=0.0))
        assert r["watch/rescored/threshold"] == pytest.approx(bar)
        assert r["watch/rescored/calibrating"] == float(len(recent) < 2)


def test_the_recipe_keys_reach_it_and_bad_ones_are_refused(root: str) -> None:
    from fastslow.config import ConfigError, load_config
    from fastslow.experiments.build import make_detector

    cfg = load_config(
        f"{root}/recipes/paper/fig7_sac_cpu.yaml",
        [
            "switching.rescored.threshold=3.3",
            "switching.rescored.calibration_episodes=16",
            "switching.rescored.support_quantile=0.99",
            "switching.rescored.support_episodes=5",
        ],
    )
    det = make_detector(cfg, "rescored")
    assert isinstance(det, RescoredDetector)
    assert (det.threshold, det.calibration_episodes, det.min_reference) == (3.3, 16, 15)
    assert det.support_episodes == 5
    assert det.warm_episodes(250) == 38  # 16 + the pair + 20 calibrating decisions
    with pytest.raises(ConfigError, match="min_reference"):
        load_config(
            f"{root}/recipes/paper/fig7_sac_cpu.yaml", ["switching.rescored.calibration_episodes=5"]
        )
    with pytest.raises(ConfigError, match="support_episodes"):
        load_config(
            f"{root}/recipes/paper/fig7_sac_cpu.yaml", ["switching.rescored.support_episodes=31"]
        )
    with pytest.raises(ConfigError, match="support gate"):
        load_config(
            f"{root}/recipes/paper/fig7_sac_cpu.yaml", ["switching.rescored.support_episodes=3"]
        )


def test_the_goal_scoreboard_pairs_each_pretraining_with_its_runs_and_is_current(
    root: str,
) -> None:
    """``benchmarks/goal_scoreboard.py``: a seed passes only with no false alarm in 30,000
    stationary steps and all four gravity changes within 500; a pretraining pairs with
    its own batch's runs, live with live and replayed with replayed; a seed missing a
    gravity is incomplete; the committed report is what the script prints today."""
    import sys

    from test_bias import _report_is_current

    sys.path.insert(0, f"{root}/benchmarks")
    try:
        from goal_scoreboard import family, scoreboard
    finally:
        sys.path.pop(0)
    assert family("fig7_sac_mass_gate/s29") == ("gate", "mass")
    assert family("fig7_sac_friction/s23") == ("cpu", "friction")
    assert family("fig7_sac_rerun/gravity=4.81-s2") == ("rerun", "gravity")

    def row(run: str, shift: str, seed: int, delay: str = "", fa: int = 0) -> dict[str, str]:
        steps = "30000" if shift == "none" else "0"
        return {"detector": "rescored", "run": run, "shift": shift, "seed": str(seed),
                "delay_steps": delay, "false_alarms": str(fa), "stationary_steps": steps,
                "commit": "abcdef0", "calibration": "continued"}  # fmt: skip

    rows = []
    for seed, fa, late in ((1, 0, "500"), (2, 1, "500"), (3, 0, "750")):
        rows.append(row(f"fig5_sac_gate/s{seed}", "none", seed, fa=fa))
        for g in ("4.81", "6.81", "12.81", "14.81"):
            rows.append(row(f"fig7_sac_gate/gravity={g}-s{seed}", f"gravity={g}", seed,
                            late if g == "12.81" else "250"))  # fmt: skip
            # another batch's and a replay's rows of the same seed must not be mixed in
            rows.append(row(f"fig7_sac_cpu/gravity={g}-s{seed}", f"gravity={g}", seed))
            rows.append(row(f"fig7_sac_gate/gravity={g}-s{seed} (replay)", f"gravity={g}", seed))
    rows.append(row("fig5_sac_match/s4", "none", 4))
    rows.append(row("fig7_sac_match/gravity=4.81-s4", "gravity=4.81", 4, "500"))
    # a pretraining and a change run replayed as one is no batch's pretraining
    rows.append(row("fig5_sac_match/s4 + fig6_sac_cpu/gravity=6.81-s4", "gravity=6.81", 4))
    lines = scoreboard(rows, "rescored", [1, 2, 3, 4, 5])
    verdicts = [line.rsplit("| ", 1)[1] for line in lines[2:7]]
    assert verdicts == ["pass", "FAIL", "FAIL", "incomplete", "no pretraining row of rescored"]
    assert lines[-2].endswith("1 of 3 pass; fail: 2, 3"), lines
    assert lines[-1].endswith("0 of 1 pass; incomplete: 4"), lines
    with pytest.raises(ValueError, match="a second rescored row"):
        twice = row("fig7_sac_gate/gravity=4.81-s1", "gravity=4.81", 1)
        scoreboard([*rows, twice], "rescored", [1])
    _report_is_current(root, "goal-scoreboard.txt", "goal_scoreboard.py")
