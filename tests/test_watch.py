"""Watching detectors (switching.watch): they see every transition and change nothing."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from test_fast_slow import LEARNED

from fastslow.config import Config, ConfigError, load_config
from fastslow.experiments import read_metrics, run_experiment


def _point_mass_sac(root: str, *overrides: str) -> Config:
    """Model-based SAC on the point mass (the fixed holdout split), one thread."""
    drop = ("switching.detector", "model.holdout_split", "model.refit_steps", "env.shifts")
    drop += ("agent.total_steps",)
    keep = [o for o in LEARNED if not o.startswith(drop)]
    return load_config(
        f"{root}/recipes/quickstart_scratch.yaml",
        [*keep, "agent.kind=sac", "run.threads=1", *overrides],
    )


def _sac_run(root: str, tmp_path: Path, name: str, *extra: str) -> list[dict]:
    """Model-based SAC on the point mass, gravity 9.81 -> 3 at step 900."""
    cfg = _point_mass_sac(
        root,
        "env.shifts=[{at_step: 900, gravity: 3.0}]",
        "agent.total_steps=1200",
        "switching.mbcd.min_steps=300",
        f"logging.root_dir={tmp_path}",
        f"logging.run_name={name}",
        *extra,
    )
    return read_metrics(run_experiment(cfg, recipe="q.yaml").run_dir.path)


def test_watching_detectors_log_their_alarms_and_change_no_metric(
    root: str, tmp_path: Path
) -> None:
    plain = _sac_run(root, tmp_path, "plain")
    watched = _sac_run(root, tmp_path, "watched", "switching.watch=[mbcd, learned, evidence]")

    def strip(rows: list[dict]) -> list[dict]:
        drop = ("time", "watch/")
        return [{k: v for k, v in r.items() if not k.startswith(drop)} for r in rows]

    assert strip(watched) == strip(plain)  # the agent did exactly the same
    episodes = [r for r in watched if "agent/mode" in r]
    for name in ("mbcd", "learned"):
        assert all(f"watch/{name}/alarms" in r for r in episodes)
    # both flag the change at 900 and raised no false alarm before it. Measured, seeds
    # 0-3: MBCD (context from step 300) at 905 / 963 / 1,015 / missed within 300 steps;
    # the learned detector (10 calibration episodes) at 1,050 / 1,150 / 1,050 / 1,150
    for name, latest in (("mbcd", 1000), ("learned", 1100)):
        alarms = [r[f"watch/{name}/alarm_at"] for r in episodes if f"watch/{name}/alarm_at" in r]
        assert alarms and 900 < alarms[0] <= latest, (name, alarms)
    # the evidence: the signed residuals turn systematic after the change. Measured
    # (seed 0): the largest |mean residual| of a dimension per episode averages 0.21
    # over the 14 scored episodes before the change and 1.66 over the 6 after it
    dims = [k for k in episodes[-1] if k.startswith("watch/evidence/r") and "rg" not in k]
    assert len(dims) == 3  # the point mass: position, velocity, reward

    def bias(r: dict) -> float:
        return max(abs(r[k]) for k in dims)

    scored = [r for r in episodes if dims[0] in r]
    before = [bias(r) for r in scored if r["step"] <= 900]
    after = [bias(r) for r in scored if r["step"] > 900]
    assert sum(after) / len(after) > 3 * sum(before) / len(before), (before, after)


def test_watch_needs_a_model_based_agent(root: str) -> None:
    recipe = f"{root}/recipes/quickstart_scratch.yaml"
    with pytest.raises(ConfigError, match=r"switching\.watch.*model-free SAC"):
        load_config(recipe, ["agent.kind=sac", "sac.model_based=false", "switching.watch=[mbcd]"])
    with pytest.raises(ConfigError, match=r"switching\.watch.*repeat"):
        load_config(recipe, ["switching.watch=[mbcd, mbcd]"])


@pytest.fixture(scope="module")
def stationary_sac(root: str, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Model-based SAC on the point mass, 900 stationary steps (fixed holdout), seed 2.

    The learned and bias detectors watch it (no metric changes, tested above), so a run
    from it can continue them (``switching.continue_detectors``) or replay instead.
    """
    tmp = tmp_path_factory.mktemp("warm")
    cfg = _point_mass_sac(
        root,
        "env.shifts=[]",
        "agent.total_steps=900",
        "run.seed=2",
        "switching.watch=[learned, bias]",
        f"logging.root_dir={tmp}",
        "logging.run_name=pre",
    )
    return run_experiment(cfg, recipe="q.yaml").run_dir.path


def _restored(pre: Path, tmp_path: Path, name: str, gravity: float, *extra: str):
    """A run from ``pre`` with gravity ``gravity`` from its first step: rows, alarms, run.json."""
    cfg = load_config(
        pre / "config.yaml",
        [
            f"env.shifts=[{{at_step: 900, gravity: {gravity}}}]",
            "agent.total_steps=1300",
            f"run.init_from={pre}",
            "switching.watch=[learned, bias]",
            f"logging.root_dir={tmp_path}",
            f"logging.run_name={name}",
            *extra,
        ],
    )
    path = run_experiment(cfg, recipe="q.yaml").run_dir.path
    rows = [r for r in read_metrics(path) if r["step"] > 900]
    alarms = {
        n: [r[f"watch/{n}/alarm_at"] for r in rows if f"watch/{n}/alarm_at" in r]
        for n in ("learned", "bias")
    }
    return rows, alarms, json.loads((path / "run.json").read_text())


def _scores(rows: list[dict]) -> dict[str, list[float]]:
    """Each watcher's CUSUM (``watch/<name>/score``) after every episode of ``rows``."""
    return {
        n: [r[f"watch/{n}/score"] for r in rows if "agent/mode" in r] for n in ("learned", "bias")
    }


def _from_pretraining(pre: Path, tmp_path: Path, name: str, gravity: float, *extra: str):
    """As :func:`_restored`, warm-started (not continued); run.json's ``warm_start``."""
    rows, alarms, status = _restored(
        pre, tmp_path, name, gravity, "switching.continue_detectors=false", *extra
    )
    return rows, alarms, status.get("warm_start")


def test_a_restored_run_calibrates_its_detectors_on_the_held_out_past(
    stationary_sac: Path, tmp_path: Path
) -> None:
    """A run that starts at a change (the Figs. 6-7 protocol) scores it from its first episode.

    Measured (seed 2, gravity 9.81 -> 3 at the start, step 900), on the two kernel paths
    of the CPU build (``ATEN_CPU_CAPABILITY=avx2`` and AVX-512, 2026-12-24): warm-started,
    the first four episodes after the change take the learned detector's CUSUM to 7.5 /
    7.55 and the bias detector's to 9.16 / 8.83 (threshold 10 for both; on AVX2 they
    alarm at 1,100 and 1,150, on AVX-512 neither does by 1,300: the refits after each
    episode absorb this change that fast on the point mass, so the alarm itself is a
    knife-edge of the kernels' rounding and is not asserted). Without the warm start
    both are still calibrating, every score 0, at 1,300. With no change the warm-started
    scores stay at or below 0.36 and nothing alarms.
    """
    rows, alarms, warm = _from_pretraining(stationary_sac, tmp_path, "warm", 3.0)
    # each replayed the held-out rows (about 20 %) of its calibration episodes
    assert 80 <= warm["learned"] <= 120 and 120 <= warm["bias"] <= 180, warm
    assert all(not a or 900 < a[0] <= 1300 for a in alarms.values()), alarms
    changed = _scores(rows)
    assert all(max(v[:4]) >= 5.0 for v in changed.values()), changed
    cold_rows, cold, none = _from_pretraining(
        stationary_sac, tmp_path, "cold", 3.0, "switching.warm_start=false"
    )
    assert none is None and not any(cold.values()), cold
    assert all(max(v) == 0.0 for v in _scores(cold_rows).values()), _scores(cold_rows)

    def strip(rs: list[dict]) -> list[dict]:
        return [{k: v for k, v in r.items() if not k.startswith(("time", "watch/"))} for r in rs]

    assert strip(rows) == strip(cold_rows)  # the warm start changed what the agent did: no
    quiet_rows, quiet, _ = _from_pretraining(stationary_sac, tmp_path, "quiet", 9.81)
    assert not any(quiet.values()), quiet
    assert all(max(v) < 1.0 for v in _scores(quiet_rows).values()), _scores(quiet_rows)


def test_a_restored_fast_slow_agent_acts_on_its_warm_started_detector(
    stationary_sac: Path, tmp_path: Path
) -> None:
    """The agent's own learned detector is warm-started too, and the agent switches on it.

    Measured (seed 2, as above): the change at the restored run's first step (900) is
    flagged at 1,100, as by the watching learned detector of the same run.
    """
    cfg = load_config(
        stationary_sac / "config.yaml",
        [
            "agent.kind=fast_slow",
            "switching.detector=learned",
            "switching.watch=[]",
            "switching.continue_detectors=false",
            "env.shifts=[{at_step: 900, gravity: 3.0}]",
            "agent.total_steps=1300",
            f"run.init_from={stationary_sac}",
            f"logging.root_dir={tmp_path}",
            "logging.run_name=agent",
        ],
    )
    path = run_experiment(cfg, recipe="q.yaml").run_dir.path
    status = json.loads((path / "run.json").read_text())
    assert 80 <= status["warm_start"]["detector"] <= 120, status["warm_start"]
    rows = [r for r in read_metrics(path) if r["step"] > 900 and "agent/mode" in r]
    detected = [r["switch/change_detected_at"] for r in rows if "switch/change_detected_at" in r]
    assert detected and 900 < detected[0] <= 1300, detected
    assert [r["agent/mode"] for r in rows if r["step"] > detected[0]][:1] == ["slow"]


def test_a_restored_run_continues_the_detectors_that_watched_its_pretraining(
    stationary_sac: Path, tmp_path: Path
) -> None:
    """Calibrated watchers of the pretraining go on where they stood; the others replay.

    Measured (seed 2, gravity 9.81 -> 3 at the restored run's first step, 900): the
    continued learned detector flags it at 1,050 on both kernel paths (AVX2 and AVX-512;
    warm-started it is the knife-edge of the test above). The bias watcher was one
    episode short of calibrated at the pretraining's checkpoint (its first scored episode
    follows the first model fit), so it is warm-started instead, and scores the change as
    above (9.16 / 8.83 within four episodes; an alarm at 1,150 on AVX2 only). With no
    change, no alarm by 1,300.
    """
    rows, alarms, status = _restored(stationary_sac, tmp_path, "continued", 3.0)
    assert status["detectors_continued"] == {"learned": "learned"}, status
    assert status["detectors_not_continued"] == {
        "bias": "still calibrating at the pretraining's checkpoint"
    }, status
    assert set(status["warm_start"]) == {"bias"}, status
    assert 900 < alarms["learned"][0] <= 1100, alarms
    assert max(_scores(rows)["bias"][:4]) >= 5.0, _scores(rows)
    assert not alarms["bias"] or 900 < alarms["bias"][0] <= 1300, alarms
    _, quiet, _ = _restored(stationary_sac, tmp_path, "quiet", 9.81)
    assert not any(quiet.values()), quiet
    # the agent's own learned detector continues the pretraining's learned watcher;
    # under other settings than the pretraining's a detector is not continued
    _, _, own = _restored(
        stationary_sac,
        tmp_path,
        "own",
        3.0,
        "agent.kind=fast_slow",
        "switching.detector=learned",
        "switching.bias.margin=2.0",
    )
    assert own["detectors_continued"] == {"detector": "learned", "learned": "learned"}, own
    assert own["detectors_not_continued"] == {"bias": "margin 1.5 there, 2.0 here"}, own
