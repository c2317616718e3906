"""``fastslow bench --only device``: the learning parts on a GPU against the CPU, one run.

Where ``torch.cuda.is_available()`` (else one ``failed`` entry says there is no device
and nothing is measured):

- ``device/equal_*``: correctness. The same weights (loaded from the CPU copy) and the
  same inputs on both devices: the SAC actor's action and both critics' values, the
  model's one-step prediction, and a SAC-adjusted iCEM plan (its CPU generator draws the
  same noise on both devices, :mod:`fastslow.devices`). ``ours`` is the largest
  absolute difference, ``baseline`` the tolerance; ``ratio`` is tolerance / difference
  (> 1: within tolerance); past the tolerance the entry is ``failed``.
- ``device/sac_update``, ``device/model_fit``, ``device/plan``: speed, the GPU against
  the CPU of this machine at its thread setting (updates/s, fit epochs/s, plans/s).
- ``device/run``: the quickstart's first 1,000 steps (``--quick``: 600) with
  ``run.device=cuda`` against ``run.device=cpu``, wall clock; its first evaluation (the
  untrained SAC actor, the same weights on both devices, the envs on the CPU either
  way) must agree to 1e-3 (relative), else the entry is ``failed``.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable

import torch

from fastslow import keys
from fastslow.bench.common import Result

__all__ = ["run"]

OBS, ACT = 17, 6


def _rate(step: Callable[[], object], n: int, sync: bool) -> float:
    for _ in range(max(3, n // 10)):
        step()
    if sync:
        torch.cuda.synchronize()
    start = time.perf_counter()
    for _ in range(n):
        step()
    if sync:
        torch.cuda.synchronize()
    return n / (time.perf_counter() - start)


def _equal(name: str, what: str, diff: float, tol: float) -> Result:
    ok = diff <= tol
    return Result(
        name=f"device/equal_{name}",
        unit="max |cuda - cpu|",
        ours=diff,
        baseline=tol,
        baseline_name="tolerance",
        ratio=(tol / diff if diff > 0 else float("inf")) if ok else None,
        note=what,
        failed=not ok,
    )


def _speed(name: str, unit: str, rates: dict[str, float], what: str, note: str) -> Result:
    """A speed entry: the device side against the CPU side, better-is-bigger."""
    return Result(
        f"device/{name}",
        unit,
        rates["dev"],
        rates["cpu"],
        what,
        rates["dev"] / rates["cpu"],
        note=note,
    )


def _transitions(n: int, gen: torch.Generator) -> dict[str, torch.Tensor]:
    return {
        "obs": torch.randn(n, OBS, generator=gen),
        "act": torch.rand(n, ACT, generator=gen) * 2 - 1,
        "next": torch.randn(n, OBS, generator=gen),
        "rew": torch.randn(n, 1, generator=gen),
    }


def _components(dev: torch.device, quick: bool) -> list[Result]:
    from tensordict import TensorDict

    from fastslow.bench.planner import paper_icem
    from fastslow.models import EnsembleTrainer, GaussianEnsemble
    from fastslow.planners import ModelReturn, PlannerPolicy, PolicyPrior
    from fastslow.sac import SACUpdate, make_sac

    on = {"cpu": torch.device("cpu"), "dev": dev}  # two sides, even where dev is the CPU
    cpu = "cpu"
    gen = torch.Generator().manual_seed(0)
    low, high = -torch.ones(ACT), torch.ones(ACT)
    data = _transitions(2_000, gen)
    td = TensorDict(
        {
            keys.OBSERVATION: data["obs"],
            keys.ACTION: data["act"],
            keys.NEXT: {
                keys.OBSERVATION: data["next"],
                keys.REWARD: data["rew"],
                keys.DONE: torch.zeros(2_000, 1, dtype=torch.bool),
                keys.TERMINATED: torch.zeros(2_000, 1, dtype=torch.bool),
            },
        },
        [2_000],
    )
    out: list[Result] = []

    # SAC: the same weights on both devices
    sacs = {d: make_sac(OBS, low, high, device=on[d]) for d in on}
    sacs["dev"].loss.load_state_dict(sacs[cpu].loss.state_dict())
    obs = data["obs"][:256]
    act = {d: sacs[d].act(obs.to(on[d])).cpu() for d in sacs}
    diff = float((act[cpu] - act["dev"]).abs().max())
    out.append(_equal("sac_actor", "SAC actor's mode, 256 observations", diff, 1e-4))
    batch = {d: td[:256].to(on[d]) for d in sacs}
    updates = {d: SACUpdate(sacs[d], fused=True) for d in sacs}
    n = 20 if quick else 100

    def update(d: str) -> Callable[[], object]:
        return lambda: updates[d](batch[d], metrics=False)

    rates = {d: _rate(update(d), n, on[d].type == "cuda") for d in sacs}
    out.append(
        _speed(
            "sac_update",
            "updates/s",
            rates,
            "the same SACUpdate on the CPU",
            "256x256 nets, batch 256, FastSACLoss, fused Adam",
        )
    )

    # the model: same weights, same fit data
    models = {d: GaussianEnsemble(OBS, ACT).to(on[d]) for d in on}
    trainer = EnsembleTrainer(models[cpu], max_epochs=2)
    trainer.fit(td, generator=torch.Generator().manual_seed(1))
    models["dev"].load_state_dict(models[cpu].state_dict())
    pred = {
        d: models[d].predict(obs.to(on[d]), data["act"][:256].to(on[d]), mode="mean")[0].cpu()
        for d in models
    }
    diff = float((pred[cpu] - pred["dev"]).abs().max())
    out.append(_equal("model", "ensemble mean prediction, 256 transitions", diff, 1e-4))
    epochs = 2 if quick else 5
    fit = {}
    for d in models:
        t = EnsembleTrainer(models[d], max_epochs=epochs, patience=10**6)
        start = time.perf_counter()
        t.fit(td.to(on[d]), generator=torch.Generator().manual_seed(2))
        if on[d].type == "cuda":
            torch.cuda.synchronize()
        fit[d] = epochs / (time.perf_counter() - start)
    out.append(
        _speed("model_fit", "epochs/s", fit, "the same fit on the CPU", "7 x 4x200, 2,000 rows")
    )
    models["dev"].load_state_dict(models[cpu].state_dict())
    sacs["dev"].loss.load_state_dict(sacs[cpu].loss.state_dict())  # the updates drew apart

    # the SAC-adjusted planner: same weights, same CPU generator seed
    def planner(d: str) -> PlannerPolicy:
        opt = paper_icem(low.to(on[d]), high.to(on[d]), torch.Generator().manual_seed(3))
        prior = PolicyPrior(models[d], sacs[d].act, 15)
        return PlannerPolicy(opt, ModelReturn(models[d], deterministic=True), prior)

    plans = {d: planner(d) for d in models}
    starts = data["obs"][:3]
    acts = {
        d: torch.stack(
            [plans[d].plan_one(s.to(on[d]), i == 0)[0].cpu() for i, s in enumerate(starts)]
        )
        for d in plans
    }
    diff = float((acts[cpu] - acts["dev"]).abs().max())
    out.append(
        _equal("plan", "iCEM 64x15x3, SAC prior, 3 consecutive plans: first actions", diff, 1e-3)
    )
    m = 5 if quick else 20

    def plan(d: str) -> Callable[[], object]:
        return lambda: plans[d].plan_one(starts[0].to(on[d]), False)

    prate = {d: _rate(plan(d), m, on[d].type == "cuda") for d in plans}
    out.append(
        _speed(
            "plan",
            "plans/s",
            prate,
            "the same planner on the CPU",
            "iCEM 64x15x3 on the 7 x 4x200 ensemble's elites, one env",
        )
    )
    return out


def _run(dev: torch.device, quick: bool) -> list[Result]:
    from fastslow.bench.e2e import QUICK, _run_recipe, recipes_dir
    from fastslow.experiments import read_metrics

    recipe = recipes_dir() / "quickstart_scratch.yaml"
    steps = 600 if quick else 1_000
    over = [o for o in QUICK if not o.startswith("agent.total_steps")]
    over.append(f"agent.total_steps={steps}")
    walls, first = {}, {}
    for side, d in (("cpu", "cpu"), ("dev", str(dev))):
        with tempfile.TemporaryDirectory(prefix="fastslow-bench-device-") as root:
            start = time.perf_counter()
            path = _run_recipe(recipe, [*over, f"run.device={d}"], root)
            walls[side] = time.perf_counter() - start
            evals = [r for r in read_metrics(path) if "eval/return_mean" in r]
            first[side] = float(evals[0]["eval/return_mean"])
    agree = abs(first["cpu"] - first["dev"]) <= 1e-3 * max(1.0, abs(first["cpu"]))
    note = (
        f"quickstart_scratch, {steps} steps; first evaluation (untrained actor) "
        f"{first['dev']:.6f} on {dev}, {first['cpu']:.6f} on the CPU"
    )
    return [
        Result(
            "device/run",
            "s",
            walls["dev"],
            walls["cpu"],
            "the same recipe with run.device=cpu",
            walls["cpu"] / walls["dev"] if agree else None,
            note=note if agree else "first evaluations differ: " + note,
            failed=not agree,
        )
    ]


def run(quick: bool = False) -> list[Result]:
    """The ``device`` group (module docstring); one ``failed`` entry without a GPU."""
    if not torch.cuda.is_available():
        return [
            Result(
                "device/available",
                "-",
                0.0,
                0.0,
                "-",
                None,
                note="no CUDA device on this machine (torch.cuda.is_available() is False): "
                "nothing measured",
                failed=True,
            )
        ]
    dev = torch.device("cuda")
    return [*_components(dev, quick), *_run(dev, quick)]
