"""Agents learn: the planner-only agent beats the random floor on a cheap task."""

from pathlib import Path

from fastslow.config import load_config
from fastslow.experiments import read_metrics, run_experiment

PENDULUM = [
    "env.name=Pendulum-v1",
    "env.max_episode_steps=200",
    "agent.total_steps=1000",
    "agent.eval_every=1000",
    "agent.eval_episodes=3",
    "agent.random_steps=200",
    "model.max_epochs=30",
    "model.hidden_size=64",
    "model.ensemble_size=3",
    "model.num_elites=2",
    "planner.population=100",
    "planner.elites=10",
    "planner.iterations=3",
    "planner.horizon=15",
]


def test_planner_agent_beats_random_on_pendulum(root: str, tmp_path: Path) -> None:
    cfg = load_config(
        f"{root}/recipes/paper/fig5_planner_reduced.yaml",
        [
            *PENDULUM,
            "agent.total_steps=2000",
            "agent.eval_every=2000",  # one evaluation, at the end: the one asserted
            "agent.eval_episodes=10",
            f"logging.root_dir={tmp_path}",
            "logging.progress=false",
        ],
    )
    result = run_experiment(cfg, recipe="fig5_planner_reduced.yaml")
    rows = read_metrics(result.run_dir.path)
    evals = [r["eval/return_mean"] for r in rows if "eval/return_mean" in r]
    # measured (10 episodes): random actions -1082 +- 214; this agent -974 +- 213 after
    # 1,000 steps (the earlier 3-episode check at 1,000 passed on lucky start states:
    # -656 +- 2 one way, -1133 +- 282 another) and -195 +- 150 after 2,000 (-284 with no
    # evaluation at 1,000, as here: evaluations draw from the run's generators)
    assert evals[-1] > -600, evals
    fits = [r for r in rows if "model/holdout_mse" in r]
    assert len(fits) == 10 and fits[-1]["model/holdout_mse"] < fits[0]["model/holdout_mse"]
    assert {r["agent/mode"] for r in rows if "agent/mode" in r} == {"random", "slow"}


def test_planner_recipe_runs_on_halfcheetah_at_a_tiny_budget(root: str, tmp_path: Path) -> None:
    cfg = load_config(
        f"{root}/recipes/paper/fig5_planner.yaml",
        [
            "env.max_episode_steps=40",
            "agent.total_steps=80",
            "agent.eval_every=80",
            "agent.eval_episodes=1",
            "agent.random_steps=40",
            "model.max_epochs=2",
            "planner.population=16",
            "planner.elites=4",
            "planner.iterations=2",
            "planner.horizon=5",
            f"logging.root_dir={tmp_path}",
            "logging.progress=false",
        ],
    )
    result = run_experiment(cfg, recipe="fig5_planner.yaml")
    assert result.run_dir.status() == "finished"
    assert "eval/return_mean" in result.summary


def test_fig5_sac_recipes_run_on_halfcheetah_at_a_tiny_budget(root: str, tmp_path: Path) -> None:
    for recipe, model_based in (("fig5_sac_reduced", "true"), ("fig5_sac", "false")):
        cfg = load_config(
            f"{root}/recipes/paper/{recipe}.yaml",
            [
                "env.max_episode_steps=40",
                "agent.total_steps=120",
                "agent.eval_every=120",
                "agent.eval_episodes=1",
                "agent.random_steps=40",
                "model.max_epochs=2",
                "sac.updates_per_step=1",
                "sac.rollouts_initial=100",
                "sac.rollouts_per_epoch=50",
                f"sac.model_based={model_based}",
                f"logging.root_dir={tmp_path}",
                "logging.progress=false",
            ],
        )
        rows = read_metrics(run_experiment(cfg, recipe=f"{recipe}.yaml").run_dir.path)
        assert ("mbpo/rollout_transitions" in rows[-1]) == (model_based == "true")
        assert any("sac/loss_qvalue" in r for r in rows)
