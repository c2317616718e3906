"""`fastslow plot`: figures and IQM tables from run directories; clear errors on bad input."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from fastslow.cli import main
from fastslow.config import load_config
from fastslow.experiments import MetricsLogger, RunDir
from fastslow.experiments.figures import PlotError, plot_figure
from fastslow.experiments.stats import aggregate, iqm


def _fake_run(
    root: Path,
    name: str,
    recipe: str,
    overrides: list[str],
    evals: dict[int, float],
    modes: dict[int, str] | None = None,
    status: str = "finished",
) -> Path:
    cfg = load_config(recipe, overrides)
    rd = RunDir.create(cfg, root=root, name=name, recipe=recipe)
    with MetricsLogger(rd) as log:
        for step in sorted(set(evals) | set(modes or {})):
            row = {}
            if modes and step in modes:
                row["agent/mode"] = modes[step]
            if step in evals:
                row["eval/return_mean"] = evals[step]
            log.log(step, row)
    rd.finish(status)
    return rd.path


def test_figure5_curves_and_iqm_table(root: str, tmp_path: Path) -> None:
    sac = f"{root}/recipes/paper/fig5_sac_reduced.yaml"
    cem = f"{root}/recipes/paper/fig5_planner_reduced.yaml"
    finals = {"SAC": [10.0, 20.0, 30.0, 1000.0], "CEM planner": [5.0, 6.0, 7.0, 8.0]}
    for seed in range(4):
        for recipe, label in ((sac, "SAC"), (cem, "CEM planner")):
            f = finals[label][seed]
            evals = {1000: 1.0, 2000: 2.0, 9000: f, 9500: f, 10000: f}
            _fake_run(tmp_path / label, f"s{seed}", recipe, [f"run.seed={seed}"], evals)
    _fake_run(tmp_path / "SAC", "s9", sac, ["run.seed=9"], {1000: 99.0}, status="running")
    free = {1000: 0.0, 9000: 3.0, 9500: 3.0, 10000: 3.0}
    _fake_run(tmp_path / "free", "s0", sac, ["sac.model_based=false"], free)
    notes: list[str] = []
    out = plot_figure(
        [tmp_path / "SAC", tmp_path / "CEM planner", tmp_path / "free"],
        5,
        tmp_path / "plots",
        echo=notes.append,
    )
    assert any("s9 is running; left out" in n for n in notes)
    rows = {r["agent"]: r for r in out["table"]}
    assert rows["SAC"]["seeds"] == 4
    # IQM of the final scores drops the best and the worst of four seeds
    assert rows["SAC"]["final"]["iqm"] == pytest.approx(25.0)
    assert rows["CEM planner"]["final"]["iqm"] == pytest.approx(6.5)
    assert rows["SAC"]["early"]["iqm"] == pytest.approx(1.5)
    # the same recipe with the model off is its own curve, not a fifth SAC seed
    assert rows["SAC, model-free"]["seeds"] == 1
    assert rows["SAC, model-free"]["final"]["iqm"] == pytest.approx(3.0)
    assert "| SAC | 9.81 | 4 |" in out["markdown"]
    for f in ("fig5.png", "fig5.pdf", "fig5.md", "fig5.json"):
        assert (tmp_path / "plots" / f).stat().st_size > 0


def _replots_the_same(data: Path, figure: int, out: dict, agents: set[str]) -> None:
    """The CSV has the documented columns and agent ids, and replots the same table."""
    with data.open() as f:
        table = list(csv.DictReader(f))
    assert list(table[0])[:6] == ["figure", "agent", "gravity", "seed", "step", "eval_return"]
    assert {r["agent"] for r in table} == agents
    again = plot_figure([], figure, data.parent / "replot", from_data=data)
    assert again["table"] == out["table"]
    assert (data.parent / "replot" / f"fig{figure}.png").stat().st_size > 0


def test_figure7_aligns_on_the_change_and_scores_the_window(root: str, tmp_path: Path) -> None:
    comb = f"{root}/recipes/paper/fig7_combined_reduced.yaml"
    sac = f"{root}/recipes/paper/fig7_sac_reduced.yaml"
    for g in (6.81, 12.81):
        for seed in range(2):
            ov = [f"run.seed={seed}", f"env.shifts.0.gravity={g}", "run.init_from=null"]
            evals = {9500: 50.0, 10000: 50.0, 10500: 10.0 + seed, 11000: 20.0 + seed}
            modes = {9750: "fast", 10250: "slow", 10750: "slow", 11250: "fast"}
            _fake_run(tmp_path / "c", f"g{g}-s{seed}", comb, ov, evals, modes)
            _fake_run(tmp_path / "s", f"g{g}-s{seed}", sac, ov, {10500: 0.0, 11000: 4.0})
    out = plot_figure(
        [tmp_path / "c", tmp_path / "s"], 7, tmp_path / "plots", save_data=tmp_path / "fig7.csv"
    )
    _replots_the_same(tmp_path / "fig7.csv", 7, out, {"combined", "sac"})
    rows = {(r["agent"], r["gravity"]): r for r in out["table"]}
    assert set(rows) == {(a, g) for a in ("combined (fast-slow)", "SAC") for g in (6.81, 12.81)}
    comb_row = rows[("combined (fast-slow)", 6.81)]
    assert comb_row["first"]["iqm"] == pytest.approx(10.5)  # the first eval after the change
    assert comb_row["window"]["iqm"] == pytest.approx(15.5)
    assert rows[("SAC", 12.81)]["window"]["iqm"] == pytest.approx(2.0)


def test_figure8_reads_the_model_error_probes(root: str, tmp_path: Path) -> None:
    recipe = f"{root}/recipes/paper/fig8_model_error_reduced.yaml"
    for seed in range(3):
        path = _fake_run(tmp_path, f"s{seed}", recipe, [f"run.seed={seed}"], {})
        data = {
            "dims": ["s0", "reward"],
            "sources": {
                "sac": {"rmse": [0.1, 0.2], "bias": [0.0, 0.01]},
                "random": {"rmse": [0.5, 0.6], "bias": [0.2 + seed, -0.3]},
            },
        }
        (path / "model_error.json").write_text(json.dumps(data))
    out = plot_figure([tmp_path], 8, tmp_path / "plots", save_data=tmp_path / "d" / "fig8.csv")
    _replots_the_same(tmp_path / "d" / "fig8.csv", 8, out, {"sac_actions", "random_actions"})
    rows = {r["agent"]: r for r in out["table"]}
    assert rows["random actions"]["rmse"]["iqm"] == pytest.approx(0.55)
    assert rows["random actions"]["reward_bias"]["iqm"] == pytest.approx(-0.3)
    assert rows["sac actions"]["abs_bias"]["iqm"] == pytest.approx(0.005)


def test_empty_or_mixed_directories_are_clear_errors(root: str, tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    with pytest.raises(PlotError, match="no run directories in it"):
        plot_figure([tmp_path / "empty"], 5, tmp_path / "plots")
    mixed = tmp_path / "mixed"
    _fake_run(mixed, "a", f"{root}/recipes/paper/fig5_sac_reduced.yaml", [], {1000: 1.0})
    _fake_run(mixed, "b", f"{root}/recipes/paper/fig8_model_error_reduced.yaml", [], {})
    with pytest.raises(PlotError, match=r"another experiment: .*mixed/b \(agent.kind model_error"):
        plot_figure([mixed], 5, tmp_path / "plots")
    envs = tmp_path / "envs"
    recipe = f"{root}/recipes/paper/fig5_sac_reduced.yaml"
    _fake_run(envs, "a", recipe, [], {1000: 1.0})
    _fake_run(envs, "b", recipe, ["env.name=fastslow/PointMass-v0"], {1000: 1.0})
    with pytest.raises(PlotError, match="different envs"):
        plot_figure([envs], 5, tmp_path / "plots")
    with pytest.raises(PlotError, match="needs runs with a gravity change"):
        plot_figure([tmp_path / "envs" / "a"], 7, tmp_path / "plots")
    assert not (tmp_path / "plots").exists()  # nothing written on an error
    assert main(["plot", str(tmp_path / "empty"), "--figure", "5"]) == 2
    with pytest.raises(PlotError, match="no such file"):
        plot_figure([], 5, tmp_path / "plots", from_data=tmp_path / "nope.csv")
    (tmp_path / "bad.csv").write_text("a,b\n1,2\n")
    with pytest.raises(PlotError, match="not a figure data file"):
        plot_figure([], 5, tmp_path / "plots", from_data=tmp_path / "bad.csv")


def test_iqm_and_bootstrap_interval() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(10.0, 1.0, size=40)
    a = aggregate(x)
    assert a.low < 10.0 < a.high and a.high - a.low < 1.5
    assert iqm([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 1e9]) == pytest.approx(3.5)
    assert aggregate([3.0]).cell() == "3.0"


def test_wall_clock_of_a_run_started_from_a_checkpoint_leaves_the_earlier_run_out() -> None:
    """A `run.init_from` run carries the earlier run's lines and continues its clock."""
    from types import SimpleNamespace

    from fastslow.experiments.data import _wall_clock

    earlier = [{"step": 250, "time": 10.0}, {"step": 500, "time": 20.0}]
    own = [{"step": 500, "time": 27.5}]  # e.g. Fig. 8's probe, at the checkpoint's step
    run = SimpleNamespace(rows=[*earlier, *own])
    assert _wall_clock(run, {"init_from": {"step": 500}}) == 7.5
    later = SimpleNamespace(rows=[*earlier, {"step": 750, "time": 31.0}])
    assert _wall_clock(later, {"init_from": {"step": 500}}) == 11.0
    assert _wall_clock(later, {}) == 31.0


def test_the_committed_fig6_data_replots_with_its_planner_agents(root: str, tmp_path: Path) -> None:
    """``--from-data`` on the planner-only agents (their recipes centre on no SAC policy)."""
    out = plot_figure([], 6, tmp_path, from_data=Path(root) / "docs/results/data/fig6.csv")
    agents = {r["agent"] for r in out["table"]}
    assert {"CEM, SAC-trained model", "CEM, fresh model", "SAC", "SAC-adjusted CEM"} <= agents


def test_matched_steps_script_tables_iqm_per_agent_and_steps_to_a_return(
    root: str, tmp_path: Path
) -> None:
    import subprocess
    import sys

    data = tmp_path / "d.csv"
    with data.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["agent", "seed", "step", "eval_return"])
        for seed, values in enumerate([[0, 100, 500], [0, 300, 900], [0, 200, 700]]):
            for step, v in zip([2500, 5000, 7500], values, strict=True):
                w.writerow(["a", seed, step, v])
        w.writerow(["b", 0, 5000, 42])
        w.writerow(["b", 2, 7500, 500])
    args = ["--steps", "5000", "7500", "--reach", "600"]
    out = subprocess.run(
        [sys.executable, f"{root}/benchmarks/matched_steps.py", str(data), *args],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    a = aggregate([100, 300, 200])
    assert f"| a | 3 | {a.iqm:.1f} [{a.low:.1f}, {a.high:.1f}] (100, 300, 200) |" in out
    assert "| b | 2 | 42.0 [42.0, 42.0] (42) | 500.0 [500.0, 500.0] (500) |" in out
    assert "a: first evaluation >= 600 per seed: never, 7,500, 7,500" in out
    paired_args = ["--steps", "2500", "5000", "7500", "--paired", "a", "b"]
    paired = subprocess.run(
        [sys.executable, f"{root}/benchmarks/matched_steps.py", str(data), *paired_args],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    # paired by seed, not by position: at 5,000 only seed 0 has both (100 - 42), at 7,500
    # only seed 2 (700 - 500), at 2,500 none
    assert "5,000: 58.0 [58.0, 58.0], 1 of 1 above zero (seeds 0: +58.0)" in paired
    assert "7,500: 200.0 [200.0, 200.0], 1 of 1 above zero (seeds 2: +200.0)" in paired
    assert "2,500: no seed has both" in paired


def test_detector_table_reads_finished_runs_and_merges_into_its_csv(
    root: str, tmp_path: Path
) -> None:
    """Delays after the change, warm-start counts, unfinished runs skipped, rows merged."""
    import subprocess
    import sys

    def make_run(name: str, status: str) -> None:
        run = tmp_path / "sweep" / name
        run.mkdir(parents=True)
        (run / "config.yaml").write_text(
            "env: {name: HalfCheetah-v5, max_episode_steps: 250, "
            "shifts: [{at_step: 30000, gravity: 4.81}]}\n"
            "agent: {kind: sac, total_steps: 31000}\n"
            "switching: {watch: [mbcd, learned, evidence]}\nrun: {seed: 1}\n"
        )
        lines = []
        for step in range(30250, 31001, 250):
            row = {"step": step, "agent/mode": "fast"}
            row |= {"watch/mbcd/alarms": 0, "watch/learned/alarms": int(step == 30750)}
            if step == 30750:
                row["watch/learned/alarm_at"] = 30510
            row |= {"watch/evidence/gated": 0.9, "watch/evidence/rg0": 0.1}
            lines.append(json.dumps(row))
        (run / "metrics.jsonl").write_text("\n".join(lines) + "\n")
        (run / "run.json").write_text(json.dumps({
            "status": status, "init_from": {"step": 30000},
            "warm_start": {"learned": 1500}, "source": {"commit": "abc"},
        }))  # fmt: skip

    make_run("g-s1", "finished")
    make_run("g-s2", "running")
    out = tmp_path / "detector.csv"
    out.write_text(
        "detector,shift,seed,delay_steps,false_alarms,stationary_steps,run\n"
        "mbcd,none,0,,0,30000,other/s0\nlearned,gravity=4.81,1,9,9,9,sweep/g-s1\n"
    )
    evidence = tmp_path / "evidence.csv"
    evidence.write_text("run,seed,shift,step,gated,rg0\nother/s0,0,none,250,1.0,0.5\n")
    printed = subprocess.run(
        [sys.executable, f"{root}/benchmarks/detector_table.py", str(tmp_path / "sweep"),
         "--out", str(out), "--evidence", str(evidence)],
        capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    with evidence.open(newline="") as fh:
        ev = list(csv.DictReader(fh))
    assert [r["run"] for r in ev] == ["other/s0"] + ["sweep/g-s1"] * 4  # merged, not replaced
    assert ev[0]["rg0"] == "0.5" and ev[1]["step"] == "30250"
    assert "skipped" in printed and "g-s2" in printed
    with out.open(newline="") as fh:
        rows = {(r["run"], r["detector"]): r for r in csv.DictReader(fh)}
    assert set(rows) == {("other/s0", "mbcd"), ("sweep/g-s1", "mbcd"), ("sweep/g-s1", "learned")}
    learned, mbcd = rows["sweep/g-s1", "learned"], rows["sweep/g-s1", "mbcd"]
    assert (learned["delay_steps"], learned["false_alarms"], learned["warm_transitions"]) == (
        "510",
        "0",
        "1500",
    )
    assert (mbcd["delay_steps"], mbcd["warm_transitions"]) == ("", "")
    assert (learned["calibration"], mbcd["calibration"]) == ("warm_start", "fixed_threshold")
    assert mbcd["stationary_steps"] == "0"
    assert rows["other/s0", "mbcd"]["stationary_steps"] == "30000"  # kept as it was


def test_a_reference_curve_sits_beside_ours_in_the_figure_and_its_table(
    root: str, tmp_path: Path
) -> None:
    """``--reference``: a peer's per-seed evaluations scored like Fig. 5's; bad files named."""
    recipe = f"{root}/recipes/paper/fig5_sac_reduced.yaml"
    _fake_run(tmp_path / "SAC", "s0", recipe, [], {1000: 1.0, 9000: 4.0, 9500: 4.0, 10000: 4.0})
    ref = tmp_path / "peer.csv"
    lines = ["label,seed,step,eval_return"]
    for seed, final in ((0, 100.0), (1, 200.0)):  # early: steps <= 3,000; final: last three
        for step, value in ((1000, 1.0 + seed), (3000, 3.0), (8000, final), (9000, final)):
            lines.append(f"peer,{seed},{step},{value}")
        lines.append(f"peer,{seed},10000,{final + 30}")
    ref.write_text("\n".join(lines) + "\n")
    out = plot_figure([tmp_path / "SAC"], 5, tmp_path / "plots", reference=ref)
    rows = {r["agent"]: r for r in out["table"]}
    assert rows["peer"]["seeds"] == 2
    assert rows["peer"]["early"]["iqm"] == pytest.approx(2.25)  # (1+3)/2 and (2+3)/2
    assert rows["peer"]["final"]["iqm"] == pytest.approx(160.0)  # 110 and 210
    assert "| peer | 9.81 | 2 |" in out["markdown"] and rows["SAC"]["seeds"] == 1
    assert (tmp_path / "plots" / "fig5.png").stat().st_size > 0
    (tmp_path / "nolabel.csv").write_text("seed,step,eval_return\n0,1,2\n")
    with pytest.raises(PlotError, match=r"nolabel.csv: reference CSV lacks column\(s\) \['label"):
        plot_figure([tmp_path / "SAC"], 5, tmp_path / "p2", reference=tmp_path / "nolabel.csv")
    (tmp_path / "twice.csv").write_text("label,seed,step,eval_return\np,0,5,1\np,0,5,2\n")
    with pytest.raises(PlotError, match=r"twice.csv:3: 'p' seed 0 has step 5 twice"):
        plot_figure([tmp_path / "SAC"], 5, tmp_path / "p2", reference=tmp_path / "twice.csv")
    bad = {
        "short.csv": ("p,0,5", r"short.csv:2: column 'eval_return' = None"),
        "inf.csv": ("p,0,inf,1", r"inf.csv:2: column 'step' = 'inf': expected a number"),
        "half.csv": ("p,0,2500.5,1", r"half.csv:2: column 'step' = '2500.5': expected a whole"),
        "apart.csv": ("p,0,5,1\np,1,6,1", r"apart.csv: the seeds of 'p' share no evaluation"),
    }
    for name, (body, message) in bad.items():
        (tmp_path / name).write_text("label,seed,step,eval_return\n" + body + "\n")
        with pytest.raises(PlotError, match=message):
            plot_figure([tmp_path / "SAC"], 5, tmp_path / "p2", reference=tmp_path / name)
    # one early threshold per label (its budget), as the runs' 30 % of total_steps
    (tmp_path / "short_seed.csv").write_text(
        "label,seed,step,eval_return\np,0,1000,1\np,0,10000,5\np,1,1000,3\n"
    )
    row = {r["agent"]: r for r in plot_figure(
        [tmp_path / "SAC"], 5, tmp_path / "p3", reference=tmp_path / "short_seed.csv"
    )["table"]}["p"]  # fmt: skip
    assert row["early"]["iqm"] == pytest.approx(2.0)  # both seeds' step 1,000 is early
    with pytest.raises(PlotError, match=r"Fig\. 5 only"):
        plot_figure([tmp_path / "SAC"], 7, tmp_path / "p2", reference=ref)
    assert not (tmp_path / "p2").exists()  # nothing written on an error


def test_fig8_paired_script_gaps_per_seed_and_the_report_is_current(
    root: str, tmp_path: Path
) -> None:
    """``benchmarks/fig8_paired.py``: each source's RMSE is the mean of its ``rmse_*``
    columns and its bias the mean absolute ``bias_*``, the gap random - SAC is paired by
    seed, unknown seeds are an error, and the committed report is what it prints today."""
    import subprocess
    import sys

    data = tmp_path / "f8.csv"
    with data.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["agent", "seed", "rmse_s0", "rmse_reward", "bias_s0", "bias_reward"])
        w.writerow(["random_actions", 1, 0.2, 0.4, -0.1, 0.3])  # rmse 0.3, |bias| 0.2
        w.writerow(["sac_actions", 0, 0.5, 0.5, 0.0, 0.0])
        w.writerow(["sac_actions", 1, 0.1, 0.1, 0.05, -0.05])  # rmse 0.1, |bias| 0.05
        w.writerow(["random_actions", 0, 0.4, 0.4, 0.2, 0.0])
    script = f"{root}/benchmarks/fig8_paired.py"
    out = subprocess.run(
        [sys.executable, script, "--data", str(data)], capture_output=True, text=True, check=True
    ).stdout
    assert "seed  0: 0.500 / 0.400 (-0.100)" in out and "seed  1: 0.100 / 0.300 (+0.200)" in out
    assert "seed  1: 0.050 / 0.200 (+0.150)" in out
    bad = subprocess.run(
        [sys.executable, script, "--data", str(data), "--seeds", "0", "7"],
        capture_output=True,
        text=True,
    )
    assert bad.returncode != 0 and "no rows for seeds [7]" in bad.stderr

    committed = Path(root, "benchmarks/results/fig8-paired.txt").read_text()
    runs = [
        [],
        ["--data", "docs/results/data/fig8_heldout.csv"],
        ["--seeds", "0", "1", "2"],
    ]
    outs = [
        subprocess.run(
            [sys.executable, script, *a], cwd=root, capture_output=True, text=True, check=True
        ).stdout
        for a in runs
    ]
    body = [line for line in committed.splitlines() if line and not line.startswith("#")]
    assert body == [
        line for o in outs for line in o.splitlines() if line and not line.startswith("#")
    ]


def test_figure_rows_script_takes_each_run_from_one_source(root: str, tmp_path: Path) -> None:
    """``benchmarks/figure_rows.py``: rows chosen by agent and seed, ``figure`` renamed,
    every other column kept, sorted by step as a number; a seed a source lacks, one run
    from two sources, or two runs under one seed of a source, is an error."""
    import subprocess
    import sys

    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    a.write_text(
        "figure,agent,seed,step,eval_return\nx,sac,0,250,1\nx,sac,1,250,2\nx,cem,0,250,3\n"
    )
    b.write_text(
        "figure,agent,seed,step,eval_return,commit\ny,cem,1,2500,5,abc\ny,cem,1,500,4,abc\n"
    )
    out = tmp_path / "o.csv"
    script = f"{root}/benchmarks/figure_rows.py"

    def run(*sources: str) -> subprocess.CompletedProcess[str]:
        cmd = [sys.executable, script, "--figure", "f", "--out", str(out), *sources]
        return subprocess.run(cmd, capture_output=True, text=True)

    assert run(f"{a}:sac:0-1", f"{b}:cem:1").returncode == 0
    with out.open() as f:
        rows = list(csv.DictReader(f))
    assert [(r["figure"], r["agent"], r["seed"], r["step"], r["commit"]) for r in rows] == [
        ("f", "cem", "1", "500", "abc"),  # by step as a number, not as text
        ("f", "cem", "1", "2500", "abc"),
        ("f", "sac", "0", "250", ""),
        ("f", "sac", "1", "250", ""),
    ]
    missing = run(f"{a}:sac:0-2")
    assert missing.returncode != 0 and "no 'sac' rows for seed 2" in missing.stderr
    twice = run(f"{a}:cem:0", f"{b}:cem:0,1")  # seed 0 from a, then again from b
    assert twice.returncode != 0 and "cem seed 0 already from" in twice.stderr
    two = tmp_path / "two.csv"
    two.write_text(
        "figure,agent,seed,step,eval_return,run\nz,sac,0,250,1,r/s0\nz,sac,0,500,2,q/s0\n"
    )
    merged = run(f"{two}:sac:0")
    assert merged.returncode != 0 and "rows of several runs ['q/s0', 'r/s0']" in merged.stderr
    # with a gravity column, one run per seed and gravity (Figs. 6 and 7)
    grid = tmp_path / "grid.csv"
    grid.write_text(
        "figure,agent,gravity,seed,step,eval_return,run\n"
        "z,sac,12.81,0,250,1,g12/s0\nz,sac,6.81,0,250,2,g6/s0\nz,sac,6.81,0,500,3,g6/s0\n"
    )
    assert run(f"{grid}:sac:0").returncode == 0
    with out.open() as f:
        assert [(r["gravity"], r["step"]) for r in csv.DictReader(f)] == [
            ("6.81", "250"),  # gravity as a number: 6.81 before 12.81
            ("6.81", "500"),
            ("12.81", "250"),
        ]
    grid.write_text(grid.read_text() + "z,sac,6.81,0,750,4,other/s0\n")
    clash = run(f"{grid}:sac:0")
    assert (
        clash.returncode != 0 and "seed 0 at gravity 6.81 has rows of several runs" in clash.stderr
    )


def test_fig6_paired_script_pairs_each_claim_by_seed_and_the_report_is_current(
    root: str, tmp_path: Path
) -> None:
    """``benchmarks/fig6_paired.py``: first evaluation and window come from the evaluations
    after the change, each claim's gap is one per seed (its mean over the gravities both
    agents have), the seeds whose pretrained SAC runs are split off, and the committed
    report is what it prints today."""
    import subprocess
    import sys

    prefixes = {
        "sac": "fig6_sac_cpu",
        "planner_sac_model": "fig6_planner_pretrained_cpu",
        "planner_fresh_model": "fig6_planner_fresh_cpu",
        "sac_adjusted_planner": "fig6_sac_planner_cpu",
    }
    # (agent, gravity, seed) -> returns at the two evaluations after the change
    after = {
        ("sac", "6.81", 0): (800, 900),
        ("sac", "12.81", 0): (600, 700),
        ("sac", "6.81", 1): (100, 100),
        ("planner_sac_model", "6.81", 0): (0, 50),
        ("planner_sac_model", "12.81", 0): (10, 70),
        ("planner_sac_model", "6.81", 1): (-20, 40),
        ("planner_fresh_model", "6.81", 0): (-100, -60),
        ("sac_adjusted_planner", "6.81", 0): (850, 850),
        ("sac_adjusted_planner", "12.81", 0): (650, 690),
        ("sac_adjusted_planner", "6.81", 1): (-10, 30),
    }
    data = tmp_path / "f6.csv"
    with data.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["agent", "gravity", "seed", "step", "eval_return", "run", "change_step"])
        for (agent, g, seed), values in after.items():
            change = 0 if agent == "planner_fresh_model" else 30000
            run = f"{prefixes[agent]}/gravity={g}-s{seed}"
            if change:
                w.writerow([agent, g, seed, change, 5000, run, change])  # before: not read
            for i, v in enumerate(values):
                w.writerow([agent, g, seed, change + 250 + 500 * i, v, run, change])
    pretrain = tmp_path / "pre.csv"
    pretrain.write_text("seed,step,eval_return\n0,30000,900\n1,25000,800\n1,30000,150\n")
    script = f"{root}/benchmarks/fig6_paired.py"
    out = subprocess.run(
        [sys.executable, script, "--data", str(data), "--pretrain", str(pretrain)],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "s0 800.0/850.0, s1 100.0/100.0" in out  # sac at 6.81: first / window
    lines = out.splitlines()

    def gaps(claim: str, subset: str) -> str:
        i = next(i for i, line in enumerate(lines) if claim in line and subset in line)
        return lines[i + 1].split("per seed: ")[1]

    # C2a first: s0 mean(0 - 800, 10 - 600) = -695; s1 -20 - 100 = -120
    assert gaps("C2a", "all seeds") == "s0 -695.0, s1 -120.0"
    assert gaps("C2a", "SAC runs") == "s0 -695.0" and gaps("C2a", "SAC does not") == "s1 -120.0"
    assert gaps("C2b", "all seeds") == "s0 -105.0"  # only 6.81 s0: -80 - 25
    assert gaps("SAC-adjusted - plain CEM", "all seeds") == "s0 +745.0, s1 +10.0"
    assert gaps("SAC-adjusted - SAC", "all seeds") == "s0 +10.0, s1 -90.0"
    # the same gaps at one gravity alone: 6.81 has both seeds, 12.81 only seed 0
    at = {g: lines[lines.index(f"== paired at gravity {g} alone") :] for g in ("6.81", "12.81")}

    def gap_at(g: str, claim: str, subset: str) -> str:
        i = next(i for i, line in enumerate(at[g]) if claim in line and subset in line)
        return at[g][i + 1].split("per seed: ")[1]

    assert gap_at("6.81", "SAC-adjusted - SAC", "all seeds") == "s0 +0.0, s1 -90.0"
    assert gap_at("12.81", "SAC-adjusted - SAC", "all seeds") == "s0 +20.0"
    assert gap_at("12.81", "C2a", "SAC runs") == "s0 -590.0"  # 10 - 600
    assert gap_at("6.81", "C2a", "SAC runs") == "s0 -800.0"  # seed 1's SAC does not run
    assert not any("C2b" in line for line in at["12.81"])  # no fresh-model run at 12.81
    bad = subprocess.run(
        [sys.executable, script, "--data", str(data), "--pretrain", str(pretrain), "--seeds", "7"],
        capture_output=True,
        text=True,
    )
    assert bad.returncode != 0 and "no Fig. 6 rows for seeds [7]" in bad.stderr

    committed = Path(root, "benchmarks/results/fig6-paired.txt").read_text()
    outs = [  # the report: every seed, then the first three (the page's 3-seed tables)
        subprocess.run(
            [sys.executable, script, *a], cwd=root, capture_output=True, text=True, check=True
        ).stdout
        for a in ([], ["--seeds", "0", "1", "2"])
    ]
    strip = [line for line in committed.splitlines() if line and not line.startswith("# python")]
    assert strip == [line for o in outs for line in o.splitlines() if line]
    heldout = Path(root, "benchmarks/results/fig6-paired-heldout.txt").read_text()
    out = subprocess.run(
        [sys.executable, script, "--data", "docs/results/data/fig6_heldout.csv"],
        cwd=root,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    strip = [line for line in heldout.splitlines() if line and not line.startswith("# python")]
    assert strip == [line for line in out.splitlines() if line]


def test_refit_bound_script_takes_amdahl_on_the_measured_parts(root: str, tmp_path: Path) -> None:
    """The bounded run's best ratio is T_before / (SAC + other of the bounded run)."""
    import subprocess
    import sys

    pair = tmp_path / "pair.csv"
    with pair.open("w", newline="") as fh:
        w = csv.writer(fh)
        head = "code commit steps wall_s model_fit_s sac_updates_s other_s first_fit_s"
        w.writerow(head.split())
        w.writerow(["old", "a" * 40, 10000, 60, 20, 20, 20, 2])
        # the new code: fits and SAC 2x faster, the rest 4x; its first fit takes 1 s
        w.writerow(["new", "b" * 40, 10000, 25, 10, 10, 5, 1])
    refits = tmp_path / "refits.csv"
    with refits.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["kind", "setting", "seed", "model_fit_s", "sac_update_s", "wall_clock_s"])
        w.writerow(["refit", "new", 0, "", "", ""])
        # seed 0: before 1000 s (fits 800, SAC 100, other 100), bounded 400 (200, 100, 100)
        w.writerow(["summary", "today", 0, 800, 100, 1000])
        w.writerow(["summary", "new", 0, 200, 100, 400])
        # seed 1: SAC-heavy, no bound reaches 2.5x: before 1000 (300, 600, 100)
        w.writerow(["summary", "today", 1, 300, 600, 1000])
        w.writerow(["summary", "new", 1, 100, 600, 800])
        # seed 2: scaled, the fit budget is exactly the new code's first fit (1 s)
        w.writerow(["summary", "today", 2, 40, 20, 70])
        w.writerow(["summary", "new", 2, 5, 20, 33])
        # seed 3: scaled, a budget of 0.5 s, above zero but below the first fit
        w.writerow(["summary", "today", 3, 37.5, 20, 67.5])
        w.writerow(["summary", "new", 3, 5, 20, 33])
    script = f"{root}/benchmarks/refit_bound.py"
    out = subprocess.run(
        [sys.executable, script, "report", "--pair", str(pair), "--refits", str(refits)],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    lines = out.splitlines()
    assert "model_fit 2.000x, sac_updates 2.000x, other 4.000x" in lines[0]
    assert "takes 1.0 s at the new code" in lines[1]
    # seed 0 as measured: 1000 / 200 = 5x, fits may take 400 - 200 = 200 s; at the new
    # code: before 400 + 50 + 25 = 475 -> 475 / (50 + 25) = 6.33x, 190 - 75 = 115 s
    assert lines[3].endswith("| 5.00x / 6.33x | 200 s / 115 s")
    # seed 1: 1000 / 700 = 1.43x, 400 - 700 = -300 s; at the new code before
    # 150 + 300 + 25 = 475, 475 / 325 = 1.46x, 190 - 325 = -135 s
    assert lines[4].endswith("| 1.43x / 1.46x | -300 s / -135 s")
    # seed 2: 70 / 28 = 2.50x, 28 - 28 = 0 s; scaled 32.5 / 12 = 2.71x, 13 - 12 = 1 s
    assert lines[5].endswith("| 2.50x / 2.71x | 0 s / 1 s")
    # seed 3: scaled 31.25 / 12 = 2.60x, 12.5 - 12 = 0.5 s: below the 1 s first fit
    assert lines[6].endswith("| 2.41x / 2.60x | -1 s / 0 s")
    assert lines[7].endswith(": 0, 2")
    bad = subprocess.run(
        [sys.executable, script, "report", "--pair", str(refits), "--refits", str(refits)],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and "refit_bound.py:" in bad.stderr

    committed = Path(root, "benchmarks/results/refit-bound.txt").read_text()
    now = subprocess.run(
        [sys.executable, script, "report"], cwd=root, capture_output=True, text=True, check=True
    ).stdout
    assert [x for x in committed.splitlines() if not x.startswith("#")] == now.splitlines()


def test_fig7_detector_gap_pairs_two_detectors_and_splits_by_alarm_step(
    root: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """``benchmarks/fig7_detector_gap.py --other``: own minus other per (gravity, seed); runs
    whose alarms came at the same step are counted apart (with how many are equal), the
    others listed with both delays and their gaps summed."""
    import sys

    sys.path.insert(0, f"{root}/benchmarks")
    try:
        from fig7_detector_gap import versus
    finally:
        sys.path.pop(0)
    own = {("4.81", 0): (400.0, 700.0), ("6.81", 0): (500.0, 800.0), ("4.81", 1): (10.0, 90.0)}
    other = {("4.81", 0): (400.0, 700.0), ("6.81", 0): (500.0, 760.0), ("4.81", 1): (10.0, 40.0)}
    delay = {("4.81", 0): "500", ("6.81", 0): "500", ("4.81", 1): "500"}
    other_delay = {("4.81", 0): "500", ("6.81", 0): "500", ("4.81", 1): ""}
    versus(own, other, delay, other_delay)
    out = capsys.readouterr().out
    assert "same alarm step 2 runs, 1 with equal first and window values" in out
    assert " 4.81 s1: delay 500 against missed, window 90.0 against 40.0 (+50.0)" in out
    assert "different alarm step: window" in out and "summed 50.0" in out


def test_the_persistent_detector_gap_report_is_current(root: str) -> None:
    """``benchmarks/results/fig7-persistent-gap.txt`` is what ``fig7_detector_gap.py``
    prints today on the committed rows of the combined agent on the persistence detector,
    paired with the oracle and with the same runs on the bias detector."""
    import subprocess
    import sys

    report = Path(root, "benchmarks/results/fig7-persistent-gap.txt").read_text()
    args = report.splitlines()[0].removeprefix("# python ").split()
    assert args[0] == "benchmarks/fig7_detector_gap.py" and "--other" in args
    out = subprocess.run(
        [sys.executable, *args], cwd=root, capture_output=True, text=True, check=True
    ).stdout
    body = [line for line in report.splitlines() if not line.startswith("#")]
    assert body == [line for line in out.splitlines() if not line.startswith("#")]
    assert "same alarm step" in out
