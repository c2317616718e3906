"""The model-error probe of the paper's Sec. V (Fig. 8): SAC actions vs random actions.

It starts from a trained learner (a run's ``run.init_from``), acts ``episodes``
episodes on the real env with the SAC policy (its mean action) and as many with uniform
random actions, and measures the model's one-step predictions on both groups of real
transitions (:func:`~fastslow.models.model_error_by_source`): error, bias and predicted
spread per state dimension. The env runs under the values in force at the checkpoint's
step (set a shift at that step to probe the model after a change). Nothing is trained.

:meth:`ModelErrorProbe.finish` writes into a directory ``model_error.json`` (the
numbers per dimension and source), ``model_error.png`` (RMSE and bias bars) and
``model_error_traces.png`` (real vs predicted one-step change of the four dimensions
where random actions are most biased, along the first episode of each source), and
returns the summary ``model_error/<source>/…``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, cast

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.data import TensorSpec
from torchrl.envs.utils import ExplorationType, RandomPolicy, set_exploration_type

from fastslow import keys
from fastslow.agents.base import AgentBase, Steps
from fastslow.agents.mbpo_learner import MBPOLearner
from fastslow.models import model_error_by_source, plot_model_error
from fastslow.models.diagnostics import one_step_predictions
from fastslow.models.ensemble import GaussianEnsemble
from fastslow.timing import Stopwatch

__all__ = ["ModelErrorProbe"]

SOURCES = ("sac", "random")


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


class _SourcePolicy(TensorDictModuleBase):
    """SAC's mean action for the first ``episodes`` episodes, random actions after."""

    def __init__(self, sac: TensorDictModuleBase, action_spec: TensorSpec, episodes: int) -> None:
        super().__init__()
        self.sac, self.random = sac, RandomPolicy(action_spec)
        self.in_keys, self.out_keys = [keys.OBSERVATION], [keys.ACTION]
        self.episodes, self.done = episodes, 0

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        if self.done >= self.episodes:
            return self.random(tensordict)
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            return self.sac(tensordict)


class ModelErrorProbe(AgentBase):
    """Measures the model's error and bias on SAC and on random actions; trains nothing.

    Its :attr:`policy` acts with SAC (deterministically) for ``episodes`` episodes, then
    at random for as many; :meth:`observe` keeps each episode under its source;
    :meth:`finish` measures and writes the report. Drive it for :attr:`probe_episodes`
    episodes of one batch each (envs that terminate early are refused: a batch must be
    one whole episode).

    Args:
        learner: The trained learner (SAC and the model).
        action_spec: The env's action spec (for the random actions).
        episodes: Episodes per source.
        timer: Unused; for the common constructor shape.
    """

    def __init__(
        self,
        learner: MBPOLearner,
        action_spec: TensorSpec,
        *,
        episodes: int = 10,
        timer: Stopwatch | None = None,
    ) -> None:
        super().__init__(timer)
        self.learner, self.episodes = learner, episodes
        self.policy = _SourcePolicy(learner.sac.fast_actor, action_spec, episodes)
        self.random_steps = None
        self.probe_episodes = 2 * episodes
        self.loop = Steps()
        self.groups: dict[str, list[TensorDictBase]] = {s: [] for s in SOURCES}

    def parts(self) -> dict[str, Any]:
        """The learner and the step count (from ``run.init_from``)."""
        return {"learner": self.learner, "loop": self.loop}

    def observe(self, batch: TensorDictBase) -> dict[str, Any]:
        """Keep the episode under the source that acted in it.

        Raises:
            ValueError: If the batch is not one whole episode (an env that terminates
                early: the probe counts one batch as one episode).
        """
        done = batch[keys.NEXT, keys.DONE].reshape(-1)
        if not bool(done[-1]) or bool(done[:-1].any()):
            raise ValueError(
                "ModelErrorProbe: a collected batch is not one whole episode (an episode "
                f"ended at step {int(done.nonzero()[0]) + 1 if done.any() else '-'} of "
                f"{done.numel()}); the probe needs envs whose episodes run to "
                "env.max_episode_steps, such as HalfCheetah"
            )
        source = SOURCES[0] if self.policy.done < self.episodes else SOURCES[1]
        self.groups[source].append(batch.reshape(-1))
        self.policy.done += 1
        return {}

    def finish(
        self, out_dir: str | Path, episode_steps: int, env_values: dict[str, Any] | None = None
    ) -> dict[str, Any]:
        """Measure both groups; write the report into ``out_dir``; return the summary.

        Args:
            out_dir: Where ``model_error.json`` and the two plots go.
            episode_steps: Steps of one episode (the traces follow the first of each).
            env_values: The env's dynamics parameters, recorded in the report.
        """
        model = self.learner.model
        # torch.cat dispatches to TensorDict's own cat; its stub says Tensor
        groups = {s: cast(TensorDictBase, torch.cat(self.groups[s])) for s in SOURCES}
        result = model_error_by_source(model, groups)
        obs_dim = groups["sac"][keys.OBSERVATION].shape[-1]
        names = [f"s{i}" for i in range(obs_dim)] + ["reward"]
        rand = groups["random"]
        # the dimensions where random actions are most biased, in units of the real spread
        real_std = (
            torch.cat(
                [
                    rand[keys.NEXT, keys.OBSERVATION] - rand[keys.OBSERVATION],
                    rand[keys.NEXT, keys.REWARD],
                ],
                -1,
            )
            .std(0)
            .clamp_min(1e-6)
        )
        dims = (result["random"]["bias"].abs() / real_std).topk(min(4, len(names))).indices.tolist()
        traces = {s: _trace(model, groups[s][:episode_steps], dims) for s in SOURCES}
        out = {
            "step": self.loop.step,
            "dims": names,
            "episodes": self.episodes,
            "env": dict(env_values or {}),
            "sources": {
                s: {k: v.tolist() for k, v in result[s].items() if k != "n"}
                | {"n": int(result[s]["n"])}
                for s in SOURCES
            },
            "trace_dims": dims,
        }
        path = Path(out_dir)
        (path / "model_error.json").write_text(json.dumps(out, indent=1) + "\n", encoding="utf-8")
        plot_model_error(result, path / "model_error.png", dim_names=names)
        _plot_traces(traces, dims, names, path / "model_error_traces.png")
        summary: dict[str, Any] = {}
        for s in SOURCES:
            summary[f"model_error/{s}/rmse_mean"] = float(result[s]["rmse"].mean())
            summary[f"model_error/{s}/abs_bias_mean"] = float(result[s]["bias"].abs().mean())
            summary[f"model_error/{s}/pred_std_mean"] = float(result[s]["pred_std"].mean())
        return summary
