"""End-to-end benchmarks: whole recipes, and where their time goes.

Every agent loop logs cumulative seconds per part (``time/model_fit_s``,
``time/sac_update_s``, ``time/act_s``, …); :func:`profile` turns a run's last metrics
line into shares of its wall clock. ``e2e/quickstart`` runs the quickstart recipe and
reports its real steps/s against a raw gymnasium loop with random actions measured in
the same process (what stepping alone costs); ``e2e/<recipe>`` runs a reduced paper
recipe and reports its wall clock against the real-env stepping inside it.
"""

from __future__ import annotations

import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym

from fastslow.bench.common import Result

__all__ = ["PARTS", "profile", "recipes_dir", "run", "run_paper"]

#: Prefix of the temporary directory the e2e runs write to (removed after each group).
TMP_PREFIX = "fastslow-bench-e2e-"

#: Profile part -> the ``time/…`` entries it sums (``env`` is collect minus act).
PARTS = {
    "model_fit": ("time/model_fit_s",),
    "mbpo_rollouts": ("time/rollout_s",),
    "sac_updates": ("time/sac_update_s",),
    "acting": ("time/act_s",),
    "eval": ("time/eval_s",),
    "logging": ("time/log_s",),
}


def recipes_dir() -> Path:
    """The repository's ``recipes/`` (next to the package in a source checkout)."""
    import fastslow

    return Path(fastslow.__file__).resolve().parents[1] / "recipes"


def profile(run_dir: str | Path) -> dict[str, Any]:
    """Where a finished run's wall clock went, from its metrics file.

    Returns:
        ``{"steps", "wall_s", "steps_per_s", "seconds": {part: s}, "shares": {part: f}}``
        with parts ``model_fit``, ``mbpo_rollouts``, ``sac_updates``, ``acting`` (the SAC
        actor or planning), ``env`` (real-env stepping and the TorchRL collector around
        it), ``eval``, ``logging`` and ``other`` (the rest: buffers, setup).
    """
    import json

    from fastslow.experiments import read_metrics

    everything = read_metrics(run_dir)
    rows = [r for r in everything if "time/collect_s" in r]
    if not rows:
        raise ValueError(f"{run_dir}: no metrics line with timings")
    status = json.loads((Path(run_dir) / "run.json").read_text(encoding="utf-8"))
    # a run started from another run's checkpoint carries that run's lines: leave them out
    since = (status.get("init_from") or {}).get("step")
    zero: dict[str, Any] = {"step": 0, "time": 0.0}
    base = next((r for r in reversed(rows) if since is not None and r["step"] <= since), zero)
    last = rows[-1]

    def spent(keys: tuple[str, ...]) -> float:
        return sum(float(last.get(k, 0.0)) - float(base.get(k, 0.0)) for k in keys)

    wall = max(float(everything[-1]["time"]) - float(base["time"]), 1e-9)
    steps = int(last["step"]) - int(base["step"])
    secs = {part: spent(ks) for part, ks in PARTS.items()}
    secs["env"] = spent(("time/collect_s",)) - secs["acting"]
    secs["other"] = max(0.0, wall - sum(secs.values()))
    return {
        "steps": steps,
        "wall_s": wall,
        "steps_per_s": steps / wall,
        "seconds": secs,
        "shares": {k: v / wall for k, v in secs.items()},
    }


def _shares_note(prof: dict[str, Any]) -> str:
    top = sorted(prof["shares"].items(), key=lambda kv: -kv[1])
    return ", ".join(f"{k} {v:.0%}" for k, v in top if v >= 0.005)


def _raw_random_rate(steps: int = 3_000, episode: int = 250) -> float:
    env = gym.make("HalfCheetah-v5")
    env.reset(seed=0)
    env.action_space.seed(0)
    start = time.perf_counter()
    for t in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated or (t + 1) % episode == 0:
            env.reset()
    elapsed = time.perf_counter() - start
    env.close()
    return steps / elapsed


def _run_recipe(path: Path, overrides: list[str], root: str) -> Path:
    from fastslow.config import load_config
    from fastslow.experiments import run_experiment

    cfg = load_config(path, [*overrides, f"logging.root_dir={root}", "logging.progress=false"])
    with warnings.catch_warnings():  # a --quick budget ends before the recipe's shifts
        warnings.filterwarnings("ignore", message="env.shifts at steps")
        return run_experiment(cfg, recipe=str(path)).run_dir.path


QUICK = [
    "agent.total_steps=1000",
    "agent.random_steps=250",
    "agent.eval_every=500",
    "agent.eval_episodes=1",
    "env.shifts=[{at_step: 500, gravity: 15.0}]",
    "switching.planner_steps=250",
    "switching.sac_burn_in=250",
    "model.max_epochs=5",
]


def run(*, quick: bool = False) -> list[Result]:
    """``e2e/quickstart``: the from-scratch quickstart recipe's real steps/s, and its profile.

    Args:
        quick: 1,000 steps (a 500-step fast phase, 250 slow) instead of the recipe's 6,000.
    """
    recipe = recipes_dir() / "quickstart_scratch.yaml"
    if not recipe.is_file():
        raise ValueError(f"e2e: {recipe} not found (run the benchmark from a source checkout)")
    with tempfile.TemporaryDirectory(prefix=TMP_PREFIX) as root:  # run dirs go with it
        prof = profile(_run_recipe(recipe, QUICK if quick else [], root))
    raw = _raw_random_rate()
    return [
        Result(
            name="e2e/quickstart",
            unit="steps/s",
            ours=prof["steps_per_s"],
            baseline=raw,
            baseline_name="raw gymnasium loop, random actions (stepping alone)",
            ratio=prof["steps_per_s"] / raw,
            note=f"{prof['steps']} steps in {prof['wall_s']:.0f} s; " + _shares_note(prof),
            profile=prof["shares"],
        )
    ]


def run_paper(*, quick: bool = False) -> list[Result]:
    """``e2e/<recipe>``: wall clock of every reduced paper recipe, and its profile.

    Hours on a 2-core CPU (each recipe is sized to finish within two); ``quick`` runs
    each for its first 1,000 steps only. ``fig5_sac_reduced`` runs first: the recipes
    that start from it (``run.init_from``) start from that run, and their wall clock
    leaves its pretraining out.
    """
    recipes = sorted((recipes_dir() / "paper").glob("*_reduced.yaml"))
    pretrain = recipes_dir() / "paper" / "fig5_sac_reduced.yaml"
    recipes.sort(key=lambda r: r != pretrain)  # the shared pretraining runs first
    with tempfile.TemporaryDirectory(prefix=TMP_PREFIX) as root:  # run dirs go with it
        return _run_paper(recipes, pretrain, root, quick)


def _run_paper(recipes: list[Path], pretrain: Path, root: str, quick: bool) -> list[Result]:
    from fastslow.config import load_config

    out, pre_dir, pre_steps = [], None, 0
    for recipe in recipes:
        ov = ["agent.total_steps=1000"] if quick else []
        base = load_config(recipe)
        if base.run.init_from is not None:  # starts from the pretraining
            ov = [f"run.init_from={pre_dir}"]
            if quick:
                ov.append(f"agent.total_steps={pre_steps + 1000}")
                if base.env.shifts:  # the change where the short pretraining ends
                    ov.append(f"env.shifts.0.at_step={pre_steps}")
        run_dir = _run_recipe(recipe, ov, root)
        if recipe == pretrain:
            pre_dir, pre_steps = run_dir, load_config(run_dir / "config.yaml").agent.total_steps
        prof = profile(run_dir)
        env_s = prof["seconds"]["env"]
        out.append(
            Result(
                name=f"e2e/{recipe.stem}",
                unit="s",
                ours=prof["wall_s"],
                baseline=env_s,
                baseline_name="real-env stepping inside the same run",
                ratio=env_s / prof["wall_s"],
                note=f"{prof['steps']} steps; " + _shares_note(prof),
                profile=prof["shares"],
            )
        )
    return out
