"""One home per hyperparameter: every tunable argument has a recipe key, and one default.

``fastslow.experiments.build.WIRING`` maps recipe keys to component arguments. These
tests hold that (1) every tunable argument with a default of every wired component is
set by a recipe key, (2) the component's own default equals the recipe's (so a
component built by hand behaves as a recipe's), and (3) every key of the sections that
build components is read somewhere.
"""

import dataclasses
import inspect

import pytest

from fastslow.config import Config
from fastslow.experiments.build import WIRING, recipe_value

#: Arguments a builder passes itself: shapes, bounds, other components, RNGs, plumbing.
PLUMBING = {
    "obs_dim", "act_dim", "low", "high", "model", "generator", "timer", "seed", "split_seed",
    "sac", "act", "sample", "learner", "planner", "eval_planner", "detector", "d_real",
    "d_art", "trainer", "done_fn", "weights", "shift_steps", "terminal_value", "device",
    "action_spec", "switch_back", "schedule",
}  # fmt: skip
#: Recipe keys read outside WIRING, and where.
READ_ELSEWHERE = {
    "agent.kind": "build_agent picks the agent",
    "agent.total_steps": "the runner's collector budget",
    "agent.eval_every": "the runner's evaluation schedule",
    "agent.eval_episodes": "the runner's evaluation (and the probe's episodes)",
    "agent.planner_eval_batch": "RealEnvs: the batched evaluation env",
    "agent.buffer_size": "D_real's capacity (make_real_buffer)",
    "sac.model_based": "make_learner builds the model side or not",
    "sac.art_capacity": "D_art's capacity",
    "planner.prior": "make_planner: zero or SAC prior",
    "switching.detector": "make_detector picks the detector",
    "switching.watch": "make_watch: the watching detectors",
    "switching.warm_start": "run_agent: warm_start_detectors, on a run from run.init_from",
    "switching.continue_detectors": "RealEnvs.start_at: continue_detectors (run.init_from)",
}


def _defaults(component) -> dict:
    out = {}
    if dataclasses.is_dataclass(component):
        for f in dataclasses.fields(component):
            if f.default is not dataclasses.MISSING:
                out[f.name] = f.default
            elif f.default_factory is not dataclasses.MISSING:
                out[f.name] = f.default_factory()
        return out
    for name, p in inspect.signature(component).parameters.items():
        if p.default is not inspect.Parameter.empty:
            out[name] = p.default
    return out


def _leaf_keys(obj, prefix: str) -> list[str]:
    keys = []
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        path = f"{prefix}.{f.name}"
        keys += _leaf_keys(value, path) if dataclasses.is_dataclass(value) else [path]
    return keys


@pytest.mark.parametrize("component", list(WIRING), ids=lambda c: c.__name__)
def test_every_tunable_argument_has_a_recipe_key_with_the_same_default(component) -> None:
    wired, cfg = WIRING[component], Config()
    defaults = _defaults(component)
    unwired = sorted(set(defaults) - set(wired) - PLUMBING)
    assert not unwired, f"{component.__name__}: no recipe key sets {unwired}"
    drift = {
        arg: (defaults[arg], recipe_value(cfg, key))
        for arg, key in wired.items()
        if arg in defaults and defaults[arg] != recipe_value(cfg, key)
    }
    assert not drift, f"{component.__name__}: default (component, recipe) differ: {drift}"


def test_every_recipe_key_of_the_component_sections_is_read() -> None:
    cfg = Config()
    used = {key for wired in WIRING.values() for key in wired.values()} | set(READ_ELSEWHERE)
    leaves = [
        k for s in ("agent", "model", "planner", "sac", "switching")
        for k in _leaf_keys(getattr(cfg, s), s)
    ]  # fmt: skip
    unread = [k for k in leaves if k not in used]
    assert not unread, f"recipe keys no component reads: {unread}"


def test_a_wired_key_reaches_the_component() -> None:
    import torch

    from fastslow.experiments.build import construct
    from fastslow.planners import CEMOptimizer

    cfg = Config()
    cfg.planner.min_std = 0.25  # once a recipe-less knob (the example)
    opt = construct(cfg, CEMOptimizer, low=-torch.ones(1), high=torch.ones(1))
    assert opt.min_std == pytest.approx(0.25)  # half-range 1
