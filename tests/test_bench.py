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
