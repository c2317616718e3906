"""The model-error probe of the paper's Sec. V (Fig. 8): SAC actions vs random actions.

It starts from a trained run (``run.init_from``), acts ``agent.eval_episodes``
episodes on the real env with the SAC policy and as many with uniform random actions,
and measures the model's one-step predictions on both groups of real transitions
(:func:`~fastslow.models.model_error_by_source`): error, bias and predicted spread per
state dimension. The env runs under the values in force at the checkpoint's step (set a
shift at that step to probe the model after a change). Nothing is trained.

Writes into the run directory ``model_error.json`` (the numbers per dimension and
source), ``model_error.png`` (RMSE and bias bars) and ``model_error_traces.png`` (real
vs predicted one-step change of the four dimensions where random actions are most
biased, along the first episode of each source), and logs ``model_error/<source>/…``.
"""

from __future__ import annotations

import json
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.envs.utils import RandomPolicy

from fastslow import keys
from fastslow.agents.common import RealEnvs, Steps
from fastslow.agents.mbpo_learner import MBPOLearner
from fastslow.experiments.context import RunContext
from fastslow.models import model_error_by_source, plot_model_error
from fastslow.models.diagnostics import one_step_predictions
from fastslow.models.ensemble import GaussianEnsemble

__all__ = ["run_model_error"]

SOURCES = ("sac", "random")


def _episodes(envs: RealEnvs, policy: Any, episodes: int, steps: int) -> TensorDictBase:
    with torch.no_grad():
        runs = [envs.env.rollout(steps, policy, break_when_any_done=True) for _ in range(episodes)]
    return torch.cat([r.reshape(-1) for r in runs])


def _trace(model: GaussianEnsemble, data: TensorDictBase, dims: list[int]) -> dict[str, Any]:
    pred, std, real = one_step_predictions(model, data)
    return {
        "real": real[:, dims].T.tolist(),
        "pred": pred[:, dims].T.tolist(),
        "std": std[:, dims].T.tolist(),
    }


def _plot_traces(traces: dict[str, Any], dims: list[int], names: list[str], path: Any) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(dims), len(SOURCES), figsize=(10, 2.2 * len(dims)), squeeze=False)
    for j, source in enumerate(SOURCES):
        tr = traces[source]
        for i in range(len(dims)):
            ax = axes[i][j]
            t = range(len(tr["real"][i]))
            pred, std = torch.tensor(tr["pred"][i]), torch.tensor(tr["std"][i])
            ax.plot(t, tr["real"][i], color="black", linewidth=0.8, label="real")
            ax.plot(t, pred.tolist(), color="tab:red", linewidth=0.8, label="model")
            ax.fill_between(
                t, (pred - 2 * std).tolist(), (pred + 2 * std).tolist(), color="tab:red", alpha=0.2
            )
            ax.set_ylabel(f"Δ{names[dims[i]]}")
            if i == 0:
                ax.set_title(f"{source} actions")
        axes[-1][j].set_xlabel("step of the episode")
    axes[0][0].legend(loc="upper right")
    fig.suptitle("one-step change: real vs model (mean ± 2σ)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def run_model_error(ctx: RunContext) -> dict[str, Any]:
    """Measure the model's error and bias on SAC and on random actions.

    Args:
        ctx: The run's config, directory, logger and progress bar; ``run.init_from``
            names the trained run.

    Returns:
        Summary metrics: mean RMSE, mean absolute bias and mean predicted spread per
        source.
    """
    cfg = ctx.cfg
    envs = RealEnvs.make(cfg)
    low, high = envs.bounds
    obs_dim = envs.env.observation_spec[keys.OBSERVATION].shape[-1]
    learner = MBPOLearner(cfg, obs_dim, low, high, model_based=True)
    loop = Steps()
    ctx.checkpoints.start({"envs": envs, "learner": learner, "loop": loop}, lambda: None)
    policies = {"sac": learner.sac.fast_actor, "random": RandomPolicy(envs.env.action_spec)}
    steps = cfg.env.max_episode_steps
    groups = {s: _episodes(envs, policies[s], cfg.agent.eval_episodes, steps) for s in SOURCES}
    result = model_error_by_source(learner.model, groups)
    names = [f"s{i}" for i in range(obs_dim)] + ["reward"]
    # the dimensions where random actions are most biased, in units of the real spread
    real_std = (
        torch.cat(
            [
                groups["random"][keys.NEXT, keys.OBSERVATION] - groups["random"][keys.OBSERVATION],
                groups["random"][keys.NEXT, keys.REWARD],
            ],
            -1,
        )
        .std(0)
        .clamp_min(1e-6)
    )
    dims = (result["random"]["bias"].abs() / real_std).topk(min(4, len(names))).indices.tolist()
    first = {s: groups[s][:steps] for s in SOURCES}
    traces = {s: _trace(learner.model, first[s], dims) for s in SOURCES}
    out = {
        "step": loop.step,
        "dims": names,
        "episodes": cfg.agent.eval_episodes,
        "env": envs.shift.values,
        "sources": {
            s: {k: v.tolist() for k, v in result[s].items() if k != "n"}
            | {"n": int(result[s]["n"])}
            for s in SOURCES
        },
        "trace_dims": dims,
    }
    path = ctx.run_dir.path
    (path / "model_error.json").write_text(json.dumps(out, indent=1) + "\n", encoding="utf-8")
    plot_model_error(result, path / "model_error.png", dim_names=names)
    _plot_traces(traces, dims, names, path / "model_error_traces.png")
    summary: dict[str, Any] = {}
    for s in SOURCES:
        summary[f"model_error/{s}/rmse_mean"] = float(result[s]["rmse"].mean())
        summary[f"model_error/{s}/abs_bias_mean"] = float(result[s]["bias"].abs().mean())
        summary[f"model_error/{s}/pred_std_mean"] = float(result[s]["pred_std"].mean())
    ctx.logger.log(loop.step, summary)
    ctx.progress.advance(ctx.cfg.agent.total_steps - ctx.progress.n)
    return summary
