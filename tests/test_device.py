"""``run.device``: the learning parts live on it, the envs stay on the CPU.

On this project's CI there is no GPU: the CUDA cases are skipped there and run where
``torch.cuda.is_available()``. The CPU cases check what does not need a second device:
placement, the policy wrapper, the device-independent random draws, and the device
bench's comparison code with the CPU standing in for the GPU.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from test_fast_slow import CHEAP

from fastslow.config import ConfigError, load_config
from fastslow.devices import OnDevice, on_device, randn, randperm
from fastslow.experiments import read_metrics, run_experiment
from fastslow.experiments.build import build_agent
from fastslow.experiments.loop import RealEnvs

DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
CUDA = pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")


def _cfg(root: str, tmp_path: Path, *over: str):
    return load_config(
        f"{root}/recipes/quickstart_scratch.yaml",
        [*CHEAP, f"logging.root_dir={tmp_path}", "logging.progress=false", *over],
    )


def _tensors(agent) -> list[tuple[str, torch.Tensor]]:
    """Every parameter and buffer of an agent's learner or planner model, by name."""
    out = []
    learner = getattr(agent, "learner", None)
    if learner is not None:
        out += [(f"sac.{n}", t) for n, t in learner.sac.loss.state_dict().items()]
        if learner.model_based:
            out += [(f"model.{n}", t) for n, t in learner.model.state_dict().items()]
        out.append(("d_real.storage", learner.d_real.storage.device))
    model = getattr(agent, "model", None)
    if model is not None and learner is None:
        out += [(f"model.{n}", t) for n, t in model.state_dict().items()]
    return out


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("kind", ["sac", "planner", "fast_slow"])
def test_the_learning_parts_live_on_run_device(
    kind: str, device: str, root: str, tmp_path: Path
) -> None:
    extra = ["planner.prior=zero"] if kind == "planner" else []
    cfg = _cfg(root, tmp_path, f"agent.kind={kind}", f"run.device={device}", *extra)
    agent = build_agent(cfg, RealEnvs.make(cfg))
    placed = _tensors(agent)
    assert placed
    for name, t in placed:
        where = t if isinstance(t, torch.device) else t.device
        assert torch.device(where).type == device, name


def test_a_missing_device_index_fails_at_load_time(root: str, tmp_path: Path) -> None:
    with pytest.raises(ConfigError) as err:
        _cfg(root, tmp_path, "run.device=cuda:99")
    assert "run.device" in str(err.value) and "'cuda:99'" in str(err.value)


def test_random_draws_are_the_generators_whatever_the_target_device() -> None:
    # on the CPU the helpers are torch's own draws (the CPU runs' numbers are unchanged)
    g1, g2 = torch.Generator().manual_seed(5), torch.Generator().manual_seed(5)
    assert torch.equal(randn(3, 4, generator=g1, device="cpu"), torch.randn(3, 4, generator=g2))
    assert torch.equal(randperm(9, generator=g1, device="cpu"), torch.randperm(9, generator=g2))
    for device in DEVICES:
        g = torch.Generator().manual_seed(1)
        x = randn(5, generator=g, device=device)
        assert x.device.type == device
        assert torch.equal(x.cpu(), torch.randn(5, generator=torch.Generator().manual_seed(1)))


@pytest.mark.parametrize("device", DEVICES)
def test_on_device_acts_there_and_writes_back_to_the_env_side(device: str) -> None:
    seen = []

    def act(obs: torch.Tensor) -> torch.Tensor:
        seen.append(obs.device.type)
        return obs[..., :1] * 2

    policy = OnDevice(TensorDictModule(act, ["observation"], ["action"]), device)
    td = TensorDict({"observation": torch.ones(2, 3)}, [2], device="cpu")
    out = policy(td)
    assert out is td and seen == [device]
    assert out["action"].device.type == "cpu" and out["action"].tolist() == [[2.0], [2.0]]
    assert on_device(policy.policy, "cpu") is policy.policy  # the CPU path is untouched


def test_the_device_bench_compares_two_sides_equal_on_the_cpu() -> None:
    from fastslow.bench.device import _components, run

    if not torch.cuda.is_available():
        (entry,) = run(quick=True)
        assert entry.failed and "no CUDA device" in entry.note
    results = {r.name: r for r in _components(torch.device("cpu"), quick=True)}
    for name in ("device/equal_sac_actor", "device/equal_model", "device/equal_plan"):
        assert not results[name].failed and results[name].ours == 0.0, name
    assert {"device/sac_update", "device/model_fit", "device/plan"} <= set(results)


@CUDA
def test_a_fast_slow_run_on_cuda_matches_the_cpu_until_sac_trains(
    root: str, tmp_path: Path
) -> None:
    """The first evaluation (the untrained actor, the same weights) agrees; it finishes."""
    rows = {}
    for device in ("cpu", "cuda"):
        cfg = _cfg(root, tmp_path / device, f"run.device={device}")
        rows[device] = [
            r for r in read_metrics(run_experiment(cfg).run_dir.path) if "eval/return_mean" in r
        ]
    assert rows["cuda"][-1]["step"] == rows["cpu"][-1]["step"]
    assert rows["cuda"][0]["eval/return_mean"] == pytest.approx(
        rows["cpu"][0]["eval/return_mean"], rel=1e-3, abs=1e-3
    )


def test_buffer_rows_saved_under_a_gpu_label_restore_into_a_cpu_buffer() -> None:
    """A GPU run's checkpoint loads on the CPU with its rows still labelled ``cuda:0``."""
    from fastslow.agents.real_data import make_real_buffer
    from fastslow.state import buffer_state, load_buffer_state

    rb = make_real_buffer(10)
    rb.extend(TensorDict({"x": torch.arange(3)}, [3]))
    state = buffer_state(rb)
    state["rows"]._device = torch.device("cuda:0")  # what map_location="cpu" leaves
    restored = make_real_buffer(10)
    load_buffer_state(restored, state)
    assert restored[:]["x"].tolist() == [0, 1, 2]
    assert restored[:]["x"].device.type == "cpu"


@CUDA
def test_watching_detectors_on_cuda_write_their_evidence_where_the_env_is(
    root: str, tmp_path: Path
) -> None:
    """Detectors whose model lives on the GPU write into the CPU env's (device-less) data."""
    cfg = _cfg(root, tmp_path, "run.device=cuda", "switching.watch=[evidence, learned, mbcd]")
    rows = read_metrics(run_experiment(cfg).run_dir.path)
    assert rows and rows[-1]["step"] == cfg.agent.total_steps
