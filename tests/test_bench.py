"""The benchmark command writes the report format the performance issue names."""

import json
import tempfile
from pathlib import Path

import pytest
import torch

from fastslow.bench import format_table, run_suite
from fastslow.cli import main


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
    for r in data["results"]:
        assert set(r) >= {"name", "unit", "ours", "baseline", "baseline_name", "ratio"}
        assert r["ours"] > 0 and r["baseline"] > 0
        assert r["ratio"] == pytest.approx(r["ours"] / r["baseline"])
    assert "model/train" in format_table(report)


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
    assert e2e["ratio"] == pytest.approx(e2e["ours"] / e2e["baseline"])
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
    from torchrl.objectives import SACLoss

    from fastslow.bench import sac as bench_sac
    from fastslow.sac import FastSACLoss, make_sac

    report = run_suite(["sac"], quick=True, out=tmp_path / "bench.json", threads=1)
    by_name = {r["name"]: r for r in report["results"]}
    assert set(by_name) == {"sac/update", "sac/update_plain", "sac/nan_guard"}
    assert all(r["ours"] > 0 and r["baseline"] > 0 for r in by_name.values())
    assert "sota" in by_name["sac/update"]["baseline_name"]
    # the TorchRL baseline runs TorchRL's own loss, not ours
    low, high = -torch.ones(bench_sac.ACT), torch.ones(bench_sac.ACT)
    sota = bench_sac._SotaUpdate(make_sac(bench_sac.OBS, low, high, loss="torchrl"))
    assert type(sota.loss) is SACLoss and not isinstance(sota.loss, FastSACLoss)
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


def test_batched_planner_evaluation_entry_times_both_ways() -> None:
    from fastslow.bench.planner import _data, _eval_batched

    result = _eval_batched(_data(600), quick=True)
    assert result.name == "planner/eval_batched"
    assert result.ours > 0 and result.baseline > 0
    assert "3 HalfCheetah episodes of 20 steps" in result.note


def test_peers_group_trains_ours_torchrl_and_sb3_on_the_same_budget(tmp_path: Path) -> None:
    """`peers` at a tiny budget: three real trainings, equal update counts, a full header."""
    pytest.importorskip("stable_baselines3")
    from fastslow.bench.peers import QUICK_RANDOM, QUICK_STEPS

    report = run_suite(["peers"], quick=True, out=tmp_path / "peers.json")
    assert report["command"] == "fastslow bench --only peers --quick"
    machine = report["machine"]
    assert set(machine) >= {"date", "source", "cpu", "threads", "cores"}
    by_name = {r["name"]: r for r in report["results"]}
    assert set(by_name) == {
        f"peers/{peer}_{what}"
        for peer in ("torchrl_sota", "sb3")
        for what in ("wall", "steps_per_s", "return")
    }
    for peer in ("torchrl_sota", "sb3"):
        wall = by_name[f"peers/{peer}_wall"]
        assert wall["ours"] > 0 and wall["baseline"] > 0
        # both peers did exactly the update count ours does: one per step after the burn-in
        assert f"the peer made {QUICK_STEPS - QUICK_RANDOM} updates" in wall["note"]
        ret = by_name[f"peers/{peer}_return"]
        assert all(abs(ret[k]) < 1e4 for k in ("ours", "baseline"))  # finite, HalfCheetah scale
    # ours is one run: the same wall clock and return against both peers
    assert by_name["peers/sb3_wall"]["ours"] == by_name["peers/torchrl_sota_wall"]["ours"]
    assert by_name["peers/sb3_return"]["ours"] == by_name["peers/torchrl_sota_return"]["ours"]
    assert "peers/sb3_wall" in format_table(report)


def test_peers_group_without_sb3_fails_before_training(monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # import raises ImportError
    with pytest.raises(ValueError, match=r"pip install 'fastslow\[peers\]'"):
        run_suite(["peers"], quick=True)
