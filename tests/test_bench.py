"""The benchmark command writes the report format the performance issue names."""

import json
from pathlib import Path

import pytest

from fastslow.bench import format_table, run_suite
from fastslow.cli import main


def test_quick_model_suite_writes_the_report(tmp_path: Path) -> None:
    out = tmp_path / "bench.json"
    report = run_suite(["model"], quick=True, out=out)
    data = json.loads(out.read_text())
    assert data == json.loads(json.dumps(report))
    assert set(data["machine"]) >= {"cores", "torch", "threads", "device"}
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
