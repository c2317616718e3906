"""The benchmark command writes the report format the performance issue names."""

import json
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
import torch

from fastslow.bench import format_table, run_suite
from fastslow.cli import main

#: Units where more is better (ratio ours / baseline) and less is better (baseline / ours).
HIGHER_IS_BETTER = {"samples/s", "GFLOP/s", "steps/s", "updates/s"}
LOWER_IS_BETTER = {"ms/action", "model evaluations", "s per evaluation"}


def _check_entry(r: dict) -> None:
    """Schema, positive finite figures, a ratio pointing the unit's way (> 1: ours better)."""
    assert set(r) >= {"name", "unit", "ours", "baseline", "baseline_name", "ratio", "note"}
    assert 0 < r["ours"] < float("inf") and 0 < r["baseline"] < float("inf"), r
    if r["ratio"] is None:
        assert r.get("failed") is True and r["note"].startswith("FAILED"), r
        return
    assert not r.get("failed")
    assert r["unit"] in HIGHER_IS_BETTER | LOWER_IS_BETTER, r["unit"]
    better = r["unit"] in HIGHER_IS_BETTER
    ours_ahead = r["ours"] > r["baseline"] if better else r["ours"] < r["baseline"]
    assert (r["ratio"] > 1) == ours_ahead, r
    expected = r["ours"] / r["baseline"] if better else r["baseline"] / r["ours"]
    assert r["ratio"] == pytest.approx(expected), r


@pytest.fixture
def one_thread() -> Iterator[None]:
    """One torch thread (tiny ops on a loaded machine), restored afterwards."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def test_quick_model_suite_writes_the_report(tmp_path: Path) -> None:
    out = tmp_path / "bench.json"
    before = torch.get_num_threads()
    try:
        report = run_suite(["model"], quick=True, out=out, threads=1)
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)
    data = json.loads(out.read_text())
    assert data == json.loads(json.dumps(report))
    assert set(data["machine"]) >= {"cores", "torch", "threads", "device"}
    assert data["machine"]["threads"] == 1
    names = [r["name"] for r in data["results"]]
    assert any(n.startswith("model/forward[") for n in names)
    assert any(n.startswith("model/train[") for n in names)
    assert any(n.startswith("model/train_bf16[") for n in names)
    for r in data["results"]:
        _check_entry(r)
    assert "model/train" in format_table(report)


def test_model_forward_entry_times_the_per_member_baseline() -> None:
    """A per-member loop slowed by a known sleep per member: its rate drops, ratio > 1."""
    import time

    from torch import nn

    from fastslow.bench import model as bench_model
    from fastslow.models import GaussianEnsemble

    class Sleep(nn.Module):
        def forward(self, x: torch.Tensor) -> torch.Tensor:
            time.sleep(0.01)
            return x

    ens = GaussianEnsemble(bench_model.OBS, bench_model.ACT, members=7, elites=5)
    nets = [nn.Sequential(*net, Sleep()) for net in bench_model._loop_members(ens)]
    r = bench_model._bench_forward(ens, nets, 400, "slowed", repeat=1).as_dict()
    _check_entry(r)
    # 7 members x 10 ms: the baseline cannot beat 7 * 400 rows / 0.07 s
    assert r["baseline"] < 7 * 400 / 0.07
    assert r["ratio"] > 1


def test_unknown_group_is_a_clear_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "--only", "nope"]) == 2
    assert "unknown benchmark group" in capsys.readouterr().err
    assert main(["bench", "--only", "model", "--threads", "0"]) == 2
    assert "threads: expected an integer >= 1, got 0" in capsys.readouterr().err


def test_quick_collect_and_e2e_groups_report_ratios_and_a_profile(tmp_path: Path) -> None:
    report = run_suite(["collect", "e2e"], quick=True, out=tmp_path / "bench.json")
    by_name = {r["name"]: r for r in report["results"]}
    assert set(by_name) == {"collect/fast_mode", "e2e/quickstart"}
    collect = by_name["collect/fast_mode"]
    assert "gymnasium" in collect["baseline_name"] and collect["unit"] == "steps/s"
    e2e = by_name["e2e/quickstart"]
    _check_entry(collect)
    _check_entry(e2e)
    # the recipe trains and plans between steps: it cannot step as fast as raw stepping
    assert e2e["ours"] < e2e["baseline"] and 0 < e2e["ratio"] < 1
    shares = e2e["profile"]
    assert set(shares) == {
        "model_fit",
        "mbpo_rollouts",
        "sac_updates",
        "acting",
        "env",
        "eval",
        "logging",
        "other",
    }
    assert all(v >= 0 for v in shares.values())
    assert sum(shares.values()) == pytest.approx(1.0, abs=0.02)
    # the quick quickstart trains SAC and plans: both show up in the profile
    assert shares["sac_updates"] > 0 and shares["acting"] > 0 and shares["model_fit"] > 0
    assert "time: " in format_table(report)


def test_paper_group_starts_the_init_from_recipes_from_the_pretraining(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """`e2e_paper` on two tiny stand-ins: the SAC pretraining, then a recipe starting from it."""
    import fastslow.bench.e2e as e2e

    tiny = (
        "env: {name: fastslow/PointMass-v0, max_episode_steps: 50}\n"
        "agent: {kind: sac, total_steps: 200, eval_every: 100, eval_episodes: 1,"
        " random_steps: 100}\n"
        "model: {hidden_size: 32, ensemble_size: 3, num_elites: 2, max_epochs: 2}\n"
        "sac: {hidden_size: 32, batch_size: 32, updates_per_step: 1, rollout_length: 1,"
        " rollouts_initial: 100, rollouts_per_epoch: 50}\n"
        "checkpoint: {every: 0}\n"
    )
    paper = tmp_path / "paper"
    paper.mkdir()
    (paper / "fig5_sac_reduced.yaml").write_text(tiny)
    (paper / "fig8_model_error_reduced.yaml").write_text(
        tiny.replace("kind: sac", "kind: model_error") + 'run: {init_from: "nowhere/s{seed}"}\n'
    )
    monkeypatch.setattr(e2e, "recipes_dir", lambda: tmp_path)
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    results = {r.name: r for r in e2e.run_paper(quick=True)}
    left = [p.name for p in scratch.iterdir() if p.name.startswith(e2e.TMP_PREFIX)]
    assert left == []  # the benchmark's run dirs are cleaned up
    assert set(results) == {"e2e/fig5_sac_reduced", "e2e/fig8_model_error_reduced"}
    assert results["e2e/fig5_sac_reduced"].ours > 0
    # the probe's wall clock leaves the copied pretraining out
    assert results["e2e/fig8_model_error_reduced"].ours < results["e2e/fig5_sac_reduced"].ours


def test_quick_sac_group_times_ours_against_faithful_baselines(tmp_path: Path) -> None:
    from torchrl.objectives import SACLoss, SoftUpdate

    from fastslow.bench import sac as bench_sac
    from fastslow.sac import FastSACLoss, make_sac

    report = run_suite(["sac"], quick=True, out=tmp_path / "bench.json", threads=1)
    by_name = {r["name"]: r for r in report["results"]}
    assert set(by_name) == {
        "sac/update",
        "sac/update_plain",
        "sac/nan_guard",
        "sac/bf16",
        "sac/plumbing",
    }
    assert all(r["ours"] > 0 and r["baseline"] > 0 for r in by_name.values())
    assert "sota" in by_name["sac/update"]["baseline_name"]
    assert "SoftUpdate" in by_name["sac/plumbing"]["baseline_name"]
    # the TorchRL baseline runs TorchRL's own loss and target update, not ours
    low, high = -torch.ones(bench_sac.ACT), torch.ones(bench_sac.ACT)
    sota = bench_sac._SotaUpdate(make_sac(bench_sac.OBS, low, high, loss="torchrl"))
    assert type(sota.loss) is SACLoss and not isinstance(sota.loss, FastSACLoss)
    assert type(sota.target_update) is SoftUpdate
    # the plain baseline's actor loss leaves the critics alone: its critic gradients
    # are those of the critic loss by itself
    plain = bench_sac._PlainSAC()
    batch = bench_sac._batch()
    torch.manual_seed(0)
    for opt in (plain.a_opt, plain.q_opt, plain.al_opt):
        opt.param_groups[0]["lr"] = 0.0
    plain(batch)
    full = [p.grad.clone() for q in plain.qs for p in q.parameters()]
    obs, act = batch["observation"], batch["action"]
    torch.manual_seed(0)
    with torch.no_grad():
        na, nlogp = plain._pi(batch["next", "observation"])
        x = torch.cat([batch["next", "observation"], na], -1)
        alpha = plain.log_alpha.exp()
        y = batch["next", "reward"] + 0.99 * (
            torch.min(plain.targets[0](x), plain.targets[1](x)) - alpha * nlogp
        )
    for q in plain.qs:
        q.zero_grad()
    q_in = torch.cat([obs, act], -1)
    sum(torch.nn.functional.mse_loss(q(q_in), y) for q in plain.qs).backward()
    alone = [p.grad for q in plain.qs for p in q.parameters()]
    assert all(torch.allclose(a, b, atol=1e-6) for a, b in zip(full, alone, strict=True))


def test_batched_planner_evaluation_entry_times_both_ways(one_thread: None) -> None:
    from fastslow.bench.planner import _data, _eval_batched

    result = _eval_batched(_data(600), quick=True, steps=8)
    assert result.name == "planner/eval_batched"
    _check_entry(result.as_dict())
    assert "3 HalfCheetah episodes of 8 steps" in result.note


PLANNER_ENTRIES = {
    "planner/cem_fp32_paper_model",
    "planner/flops_paper_model",
    "planner/cem_fp32_ensemble",
    "planner/flops_ensemble",
    "planner/bf16_ensemble",
    "planner/bf16",
    "planner/icem_evals",
    "planner/equal_quality",
    "planner/eval_batched",
}


def _icem_evaluations(pop: int, iterations: int) -> int:
    """Candidates iCEM evaluates cold (decay 1.25, kept elites 0.3, the mean last)."""
    elites = max(pop // 10, 4)
    total = 0
    for i in range(iterations):
        total += max(int(pop * 1.25 ** (-i)), 2 * elites) + (round(0.3 * elites) if i else 0)
    return total + 1


def test_tiny_planner_group_reports_ratios_of_its_own_measurements(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, one_thread: None
) -> None:
    """The planner group at TINY through the suite: schema, and figures recomputed."""
    import re

    from fastslow.bench import planner

    size = planner.TINY
    monkeypatch.setattr(planner, "QUICK", size)
    report = run_suite(["planner"], quick=True, out=tmp_path / "bench.json", threads=1)
    by_name = {r["name"]: r for r in report["results"]}
    assert set(by_name) == PLANNER_ENTRIES
    for r in by_name.values():
        _check_entry(r)
    # plain CEM (TorchRL's settings): every iteration's population, plus the final mean
    plain_evals = size.iterations * size.population + 1
    for label, members, hidden in (
        ("paper_model", 1, 1),
        ("ensemble", size.ensemble_members, 3),
    ):
        cem, flops = by_name[f"planner/cem_fp32_{label}"], by_name[f"planner/flops_{label}"]
        assert "TorchRL CEMPlanner" in cem["baseline_name"]
        # FLOPs of the work done: the mean half of the 18-wide head, 23-wide input,
        # 200-wide hidden layers, every candidate on every member at every step
        per_row = 2 * (23 * 200 + hidden * 200 * 200 + 200 * 18)
        work = plain_evals * size.horizon * members * per_row
        # the rate comes from the equal-work entry's own timing of ours, same run
        assert flops["ours"] == pytest.approx(work / (cem["ours"] / 1000) / 1e9, rel=1e-9)
        assert flops["measured"]["flops_per_plan"] == work
    icem = by_name["planner/icem_evals"]
    assert icem["baseline"] == plain_evals
    eq = by_name["planner/equal_quality"]
    for r in (icem, eq):
        m = r["measured"]
        if r.get("failed"):  # possible at this size; then the best reached stays below
            assert m["best_return"] < m["target_return"]
        else:
            assert m["ours_return"] >= m["target_return"]
    if not icem.get("failed"):
        pop = int(re.search(r"iCEM population (\d+)", icem["note"]).group(1))
        assert icem["ours"] == _icem_evaluations(pop, size.iterations)
    # equal_quality's target is TorchRL's measured return, not our plain CEM standing in
    assert eq["measured"]["target_return"] != icem["measured"]["target_return"]
    assert "TorchRL's, measured" in eq["note"]
    assert "planner/equal_quality" in format_table(report)


def test_planner_torchrl_baseline_plans_on_our_snapshot_without_checks_or_gathers(
    monkeypatch: pytest.MonkeyPatch, one_thread: None
) -> None:
    """TorchRL's CEMPlanner on the lean env: our returns, none of ModelEnv's extra work."""
    from torchrl.modules.planners.cem import _PrecomputedActionsSequentialSetter

    import fastslow.models.module as module
    from fastslow.bench import planner
    from fastslow.models import GaussianEnsemble
    from fastslow.planners import ModelReturn

    size = planner.TINY
    for members in (1, 3):
        torch.manual_seed(0)
        model = GaussianEnsemble(planner.OBS, planner.ACT, members=members, elites=members)
        objective = ModelReturn(model, deterministic=True)
        net_flops = planner._flops_per_row(objective.network())
        assert net_flops == 2 * (23 * 200 + 200 * 200 + 200 * 18)  # no log-variance half
        obs = torch.randn(planner.OBS)
        planner_, env = planner._torchrl(objective, size)
        # the env rolls out what ours rolls out: equal returns for equal actions
        acts = torch.rand(5, size.horizon, planner.ACT) * 2 - 1
        roll = env.rollout(
            size.horizon,
            policy=_PrecomputedActionsSequentialSetter(acts),
            auto_reset=False,
            tensordict=env.start(obs).expand(5).clone(),
            break_when_any_done=False,
        )
        torch.testing.assert_close(roll["next", "reward"].sum((-2, -1)), objective(obs, acts))

        def banned(*args: object, **kwargs: object) -> None:
            raise AssertionError("the baseline paid a check or a member gather")

        with monkeypatch.context() as patch:
            patch.setattr(module, "check_tensor", banned)
            patch.setattr(GaussianEnsemble, "predict", banned)
            patch.setattr(GaussianEnsemble, "step_members", banned)
            seq = planner._torchrl_plan(planner_, env, obs, seed=3)
            # the rebuilt sequence is the planner's own: its first action is what a
            # plain call under the same seed returns
            torch.manual_seed(3)
            with torch.no_grad():
                action = planner_(env.start(obs))["action"]
        assert seq.shape == (size.horizon, planner.ACT)
        torch.testing.assert_close(seq[0], action)


def test_planner_group_reports_unreached_targets_as_failures_and_times_a_slowed_baseline(
    monkeypatch: pytest.MonkeyPatch, one_thread: None
) -> None:
    """Targets no configuration can reach -> failed, ratio None; a slower TorchRL -> ratio > 1."""
    import dataclasses
    import time

    from fastslow.bench import planner
    from fastslow.bench.common import Result

    unreachable = 1e9
    cem_reference = planner._cem_reference

    def cem_out_of_reach(*args: object, **kwargs: object) -> tuple[float, float]:
        return unreachable, cem_reference(*args, **kwargs)[1]  # type: ignore[arg-type]

    monkeypatch.setattr(planner, "_cem_reference", cem_out_of_reach)
    monkeypatch.setattr(planner, "_torchrl_reference", lambda *a, **k: unreachable)
    pause = 0.01
    step = planner._LeanModelEnv._step

    def slow_step(self, tensordict):  # type: ignore[no-untyped-def]
        time.sleep(pause)
        return step(self, tensordict)

    monkeypatch.setattr(planner._LeanModelEnv, "_step", slow_step)
    size = dataclasses.replace(planner.TINY, repeat=3)
    results = {r.name: r.as_dict() for r in planner.run(size=size)}
    for r in results.values():
        _check_entry(r)
    for name in ("planner/icem_evals", "planner/equal_quality"):
        r = results[name]
        assert r["failed"] is True and r["ratio"] is None
        assert r["note"].startswith("FAILED")
        # what was reached is reported, never the target
        assert r["measured"]["target_return"] == unreachable
        assert r["measured"]["best_return"] < 1e3
        assert "ours_return" not in r["measured"]
    # failing, iCEM's figure is the largest population's evaluations
    assert results["planner/icem_evals"]["ours"] == _icem_evaluations(
        size.icem_populations[-1], size.iterations
    )
    # the TorchRL timings are the slowed env's: at least one pause per model step
    floor_ms = 1000 * pause * size.iterations * size.horizon
    for name in ("planner/cem_fp32_paper_model", "planner/cem_fp32_ensemble"):
        assert results[name]["baseline"] >= floor_ms
        assert results[name]["ratio"] > 1
    assert results["planner/equal_quality"]["baseline"] >= floor_ms
    table = format_table({"results": list(results.values())})
    assert "FAILED: none of" in table
    with pytest.raises(ValueError, match="no ratio"):
        Result("x/y", "s", 1.0, 1.0, "b", 1.0, failed=True)


def test_peers_group_trains_ours_torchrl_and_sb3_on_the_same_budget(tmp_path: Path) -> None:
    """`peers` at a tiny budget: three real trainings, equal update counts, a full header."""
    pytest.importorskip("stable_baselines3")
    from fastslow.bench.peers import QUICK_RANDOM, QUICK_STEPS

    report = run_suite(["peers"], quick=True, out=tmp_path / "peers.json")
    assert report["command"] == "fastslow bench --only peers --quick"
    machine = report["machine"]
    assert set(machine) >= {"date", "source", "cpu", "threads", "cores"}
    assert machine["date"] < report["ended"]  # the header is read when the run starts
    by_name = {r["name"]: r for r in report["results"]}
    assert set(by_name) == {
        f"peers/{peer}_{what}"
        for peer in ("torchrl_sota", "sb3")
        for what in ("wall", "steps_per_s", "return")
    } | {"peers/sb3_bound", "peers/sb3_bf16_wall", "peers/sb3_bf16_return"}
    # the bound: SB3's wall clock over ours' update seconds, which are part of ours' wall
    bound = by_name["peers/sb3_bound"]
    assert 0 < bound["ours"] < by_name["peers/sb3_wall"]["ours"]
    assert bound["baseline"] == by_name["peers/sb3_wall"]["baseline"]
    assert bound["ratio"] >= by_name["peers/sb3_wall"]["ratio"]
    for peer in ("torchrl_sota", "sb3"):
        wall = by_name[f"peers/{peer}_wall"]
        assert wall["ours"] > 0 and wall["baseline"] > 0
        # the peers make one update per step after the burn-in; ours also trains on the
        # episode that ends it (250 updates more)
        assert f"the peer {QUICK_STEPS - QUICK_RANDOM}" in wall["note"]
        assert f"ours {QUICK_STEPS - QUICK_RANDOM + 250}," in wall["note"]
        ret = by_name[f"peers/{peer}_return"]
        assert all(abs(ret[k]) < 1e4 for k in ("ours", "baseline"))  # finite, HalfCheetah scale
    # ours is one run: the same wall clock and return against both peers
    assert by_name["peers/sb3_wall"]["ours"] == by_name["peers/torchrl_sota_wall"]["ours"]
    assert by_name["peers/sb3_return"]["ours"] == by_name["peers/torchrl_sota_return"]["ours"]
    assert "peers/sb3_wall" in format_table(report)
    # the bf16 entry: a second run of ours, against the same SB3 run
    bf16 = by_name["peers/sb3_bf16_wall"]
    assert bf16["baseline"] == by_name["peers/sb3_wall"]["baseline"]
    assert "sac.precision=bfloat16" in bf16["note"]  # read back from the run's config.yaml


def test_peers_group_without_sb3_fails_before_training(monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # import raises ImportError
    with pytest.raises(ValueError, match=r"pip install -e '\.\[peers\]'"):
        run_suite(["peers"], quick=True)
