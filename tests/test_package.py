"""The pretrained agent that ships with fastslow: provenance, integrity, a running cheetah."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import torch
from test_pretrained import _run, pretrain  # noqa: F401  (the module-scoped fixture)

import fastslow.experiments.package as package
from fastslow.agents import evaluate
from fastslow.cli import main
from fastslow.experiments import read_metrics
from fastslow.experiments.build import make_learner
from fastslow.experiments.loop import RealEnvs
from fastslow.experiments.pretrained import InitError, load_pretrained
from fastslow.models import EnsembleTrainer, GaussianEnsemble

NAME = "halfcheetah-mbpo-30k"


def test_the_packaged_checkpoint_is_small_and_says_where_it_came_from() -> None:
    path, meta, payload = package.load_packaged(f"pretrained:{NAME}")
    assert path.stat().st_size <= 10_000_000
    assert meta["recipe"] == "recipes/paper/fig5_sac_cpu.yaml" and meta["steps"] == 30_000
    assert meta["source_commit"] and meta["seed"] == 1 and meta["eval_return"] >= 300
    learner = payload["parts"]["learner"]
    assert learner["d_art"]["rows"] is None and learner["d_real"]["rows"].shape[0] == 10_000


def test_its_sac_policy_runs_at_standard_gravity() -> None:
    pre = load_pretrained(f"pretrained:{NAME}")
    envs = RealEnvs.make(pre.cfg)
    learner = make_learner(pre.cfg, envs, model_based=True)
    learner.load_state_dict(pre.payload["parts"]["learner"])
    torch.manual_seed(0)
    out = evaluate(envs.eval_env, learner.sac.fast_actor, episodes=1, max_steps=250)
    # measured: 1,027 over 10 episodes at the pretraining's last evaluation (sidecar)
    assert out["return_mean"] >= 300, out


@pytest.fixture
def packaged_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setattr(package, "PACKAGED", tmp_path)
    return tmp_path


def test_a_missing_or_corrupted_package_names_the_file_and_the_rebuild(
    packaged_dir: Path,
) -> None:
    with pytest.raises(InitError, match=rf"{NAME}\.pt does not exist.*fastslow package"):
        load_pretrained(f"pretrained:{NAME}")
    shutil.copy(package.Path(__file__).parent.parent / "fastslow/data/pretrained" / f"{NAME}.json",
                packaged_dir)  # fmt: skip
    data = bytearray((Path(package.__file__).parent.parent / "data/pretrained" / f"{NAME}.pt")
                     .read_bytes())  # fmt: skip
    data[-100] ^= 0xFF  # one flipped byte
    (packaged_dir / f"{NAME}.pt").write_bytes(bytes(data))
    with pytest.raises(
        InitError, match=rf"{NAME}\.pt is corrupted.*fig5_sac_cpu.*fastslow package"
    ):
        load_pretrained(f"pretrained:{NAME}")


def test_the_documented_command_packages_a_run_that_a_new_run_starts_from(
    pretrain: Path,  # noqa: F811
    packaged_dir: Path,
    root: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture,
) -> None:
    assert main(["package", str(pretrain), "tiny", "--keep-real", "300"]) == 0
    assert "wrote" in capsys.readouterr().out
    _, meta, payload = package.load_packaged("pretrained:tiny")
    assert meta["kept_real_transitions"] == 300 and meta["steps"] == 400
    # the kept rows (the newest 300 of 400) keep the holdout assignment they had
    state = payload["parts"]["learner"]["trainer"]
    before = EnsembleTrainer(GaussianEnsemble(2, 1, members=2, elites=1), split_seed=0)
    after = EnsembleTrainer(GaussianEnsemble(2, 1, members=2, elites=1))
    after.load_state_dict({**state, "optimizer": after.optimizer.state_dict()})
    assert (state["row_offset"], state["split_seed"]) == (100, 0)
    assert torch.equal(before.holdout_mask(400)[100:], after.holdout_mask(300))
    agent = ["agent.kind=fast_slow", "switching.planner_steps=100", "switching.sac_burn_in=50"]
    change = "env.shifts=[{at_step: 400, gravity: 3.0}]"
    out = _run(root, tmp_path, "pkg", *agent, change, "agent.total_steps=600",
               "run.init_from=pretrained:tiny")  # fmt: skip
    rows = read_metrics(out.run_dir.path)
    steps = [r["step"] for r in rows if "agent/mode" in r]
    assert steps[0] <= 400 < steps[-1] == 600  # the pretraining's curve, then the new run
    modes = [r["agent/mode"] for r in rows if r.get("step", 0) > 400 and "agent/mode" in r]
    # the change at the init step is flagged in the first episode: slow from the next
    assert modes[:2] == ["fast", "slow"] and "model/holdout_mse" in rows[-1]


def test_a_package_written_elsewhere_starts_a_planner_as_its_run_directory_does(
    pretrain: Path,  # noqa: F811
    root: str,
    tmp_path: Path,
) -> None:
    """``--out DIR`` keeps a pretraining outside the package: ``run.init_from`` takes the
    file's path (``{seed}`` replaced); with all of ``D_real`` kept, a planner run (which
    uses no ``D_art``) gives the same metrics from the file as from the run directory."""
    out = tmp_path / "kept"
    argv = ["package", str(pretrain), "pre-s0", "--keep-real", "400", "--out", str(out)]
    assert main(argv) == 0
    meta = json.loads((out / "pre-s0.json").read_text())
    assert meta["command"].endswith(f"--out {out}") and meta["kept_real_transitions"] == 400
    assert not (package.PACKAGED / "pre-s0.pt").exists()
    change = ["agent.kind=planner", "planner.prior=zero", "agent.total_steps=500",
              "env.shifts=[{at_step: 400, gravity: 3.0}]"]  # fmt: skip
    runs = [
        _run(root, tmp_path, name, *change, f"run.init_from={src}").run_dir.path
        for name, src in (("dir", pretrain), ("file", out / "pre-s{seed}.pt"))
    ]
    strip = [
        {k: v for k, v in r.items() if not k.startswith("time")} for run in runs
        for r in read_metrics(run)
    ]  # fmt: skip
    half = len(strip) // 2
    assert strip[:half] == strip[half:] and any("eval/return_mean" in r for r in strip)
    bad = bytearray((out / "pre-s0.pt").read_bytes())
    bad[-100] ^= 0xFF
    (out / "pre-s0.pt").write_bytes(bytes(bad))
    with pytest.raises(InitError, match=r"pre-s0\.pt is corrupted"):
        load_pretrained(out / "pre-s{seed}.pt", seed=0)


def test_the_kept_pretrainings_are_intact_and_end_where_their_committed_curves_do(
    root: str,
) -> None:
    """Every file of ``docs/results/pretrained/`` (Figs. 6-8 start from them) is whole
    (its sidecar's sha256) and is the run whose curve ``pretrain_kept.csv`` holds: the
    same seed, run, commit and last evaluation."""
    import csv
    import hashlib

    with Path(root, "docs/results/data/pretrain_kept.csv").open() as f:
        rows = list(csv.DictReader(f))
    last: dict[int, dict[str, str]] = {}
    for r in rows:
        if int(r["seed"]) not in last or int(r["step"]) > int(last[int(r["seed"])]["step"]):
            last[int(r["seed"])] = r
    files = sorted(Path(root, "docs/results/pretrained").glob("fig5_sac_cpu-s*.pt"))
    assert sorted(int(p.stem.rsplit("-s", 1)[1]) for p in files) == sorted(last)
    for path in files:
        meta = json.loads(path.with_suffix(".json").read_text())
        assert hashlib.sha256(path.read_bytes()).hexdigest() == meta["sha256"], path.name
        row = last[meta["seed"]]
        assert path.stem == f"fig5_sac_cpu-s{meta['seed']}" and meta["steps"] == int(row["step"])
        assert meta["eval_return"] == float(row["eval_return"]), path.name
        assert meta["source_commit"] == row["commit"], path.name
        assert meta["source_run"].endswith(row["run"]), path.name
        assert meta["kept_real_transitions"] == meta["steps"] == 30_000
