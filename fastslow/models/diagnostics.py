"""How good is the model where each system acts? Error and bias by action source.

The paper's Fig. 8 compares the model's predictions for transitions taken with SAC
actions against transitions taken with uniform random actions, and finds the latter
have larger error and a systematic bias (Sec. V). :func:`model_error_by_source`
measures exactly that, per state dimension, on real transitions grouped by where their
actions came from.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import torch
from tensordict import TensorDictBase
from torch import Tensor

from fastslow.models.ensemble import GaussianEnsemble
from fastslow.models.trainer import transitions

__all__ = ["episode_error", "model_error_by_source", "one_step_predictions", "plot_model_error"]


@torch.no_grad()
def episode_error(model: GaussianEnsemble, data: TensorDictBase) -> float:
    """The model's one-step error on real transitions (``model/episode_error``).

    The mean squared error of the model's mean prediction (``predict(mode="mean")``)
    in normalised target units (state change and reward, scaled by the last fit's
    target statistics). Called on a new episode *before* the model is refitted on it,
    it says how well the model knew transitions it has not trained on; every
    model-based agent logs it per episode.

    Examples:
        >>> from tensordict import TensorDict
        >>> model = GaussianEnsemble(2, 1, members=2, elites=1, hidden_size=8)
        >>> data = TensorDict({"observation": torch.zeros(4, 2), "action": torch.zeros(4, 1),
        ...     "next": {"observation": torch.zeros(4, 2), "reward": torch.zeros(4, 1)}}, [4])
        >>> episode_error(model, data) >= 0
        True
    """
    device = model.in_mean.device
    obs, act, nxt, rew = (t.to(device) for t in transitions(data))
    pred, pred_rew = model.predict(obs, act, mode="mean")
    err = model.targets(obs, pred, pred_rew) - model.targets(obs, nxt, rew)
    return float(err.pow(2).mean())


@torch.no_grad()
def one_step_predictions(
    model: GaussianEnsemble, data: TensorDictBase
) -> tuple[Tensor, Tensor, Tensor]:
    """The elites' mean prediction, its total spread and the real value, per transition.

    Returns:
        ``(pred, std, real)``, each ``[N, obs_dim + 1]``: the change of state, then the
        reward; ``std`` is aleatoric plus epistemic.
    """
    device = model.in_mean.device
    obs, act, next_obs, rew = (t.to(device) for t in transitions(data))
    k = model.num_elites
    x = model.normalize_inputs(obs, act)
    mean, logvar = model(x.expand(k, *x.shape), model.elite_idx)
    mean = mean * model.out_std + model.out_mean
    var = torch.exp(logvar) * model.out_std**2
    spread = (var.mean(0) + mean.var(0, unbiased=False)).sqrt()
    return mean.mean(0), spread, torch.cat([next_obs - obs, rew], -1)


@torch.no_grad()
def model_error_by_source(
    model: GaussianEnsemble, groups: Mapping[str, TensorDictBase]
) -> dict[str, dict[str, Tensor]]:
    """One-step prediction error, bias and predicted spread, per group and dimension.

    The prediction is the elites' average mean; the predicted standard deviation is the
    elites' total (aleatoric plus epistemic) spread. Dimensions are the observation
    dimensions of the next state, then the reward.

    Args:
        model: The ensemble.
        groups: Real transitions by action source, e.g. ``{"sac": ..., "random": ...}``.

    Returns:
        ``{group: {"rmse": [D], "bias": [D], "pred_std": [D], "n": [1]}}`` with
        ``D = obs_dim + 1`` and ``bias = mean(predicted - real)``.

    Examples:
        >>> from tensordict import TensorDict
        >>> model = GaussianEnsemble(2, 1, members=2, elites=2)
        >>> td = TensorDict({"observation": torch.zeros(5, 2), "action": torch.zeros(5, 1),
        ...                  "next": {"observation": torch.zeros(5, 2),
        ...                           "reward": torch.zeros(5, 1)}}, [5])
        >>> out = model_error_by_source(model, {"random": td})
        >>> out["random"]["rmse"].shape
        torch.Size([3])
    """
    result = {}
    for name, data in groups.items():
        pred, spread, real = one_step_predictions(model, data)
        err = pred - real
        result[name] = {
            "rmse": err.pow(2).mean(0).sqrt().cpu(),
            "bias": err.mean(0).cpu(),
            "pred_std": spread.mean(0).cpu(),
            "n": torch.tensor([real.shape[0]]),
        }
    return result


def plot_model_error(
    result: Mapping[str, Mapping[str, Tensor]],
    path: str | Path,
    *,
    dim_names: Sequence[str] | None = None,
) -> Path:
    """Bar plots of RMSE and bias per dimension, one bar colour per group.

    Args:
        result: The output of :func:`model_error_by_source`.
        path: Where to save (``.png`` or ``.pdf``).
        dim_names: Names of the dimensions; default ``s0 … s{D-2}, reward``.

    Returns:
        The path written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = list(result)
    d = result[groups[0]]["rmse"].numel()
    names = list(dim_names) if dim_names else [f"s{i}" for i in range(d - 1)] + ["reward"]
    fig, axes = plt.subplots(2, 1, figsize=(max(6, 0.45 * d * len(groups)), 6), sharex=True)
    width = 0.8 / len(groups)
    xs = torch.arange(d, dtype=torch.float32)
    for i, g in enumerate(groups):
        for ax, stat in zip(axes, ("rmse", "bias"), strict=False):
            ax.bar((xs + i * width).tolist(), result[g][stat].tolist(), width, label=g)
    axes[0].set_ylabel("RMSE")
    axes[1].set_ylabel("bias (pred - real)")
    axes[1].axhline(0.0, color="black", linewidth=0.5)
    axes[1].set_xticks((xs + 0.4 - width / 2).tolist(), names, rotation=45)
    axes[0].legend()
    fig.suptitle("one-step model error by action source")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path
