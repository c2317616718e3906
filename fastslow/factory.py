"""The one place where recipe sections become objects.

Components take plain typed arguments; these functions read a config section and call
them, so a reader can trace every key to the argument it sets.
"""

from __future__ import annotations

import torch

from fastslow.config import ModelConfig, PlannerConfig
from fastslow.models import EnsembleTrainer, GaussianEnsemble, recency_weights
from fastslow.planners import (
    ActionFn,
    CEMOptimizer,
    ModelReturn,
    PlannerPolicy,
    PolicyPrior,
    ZeroPrior,
)

__all__ = ["make_model", "make_model_trainer", "make_planner", "make_sample_weights"]


def make_model(
    cfg: ModelConfig, obs_dim: int, act_dim: int, device: str | torch.device = "cpu"
) -> GaussianEnsemble:
    """The dynamics ensemble of a recipe's ``model`` section.

    Examples:
        >>> model = make_model(ModelConfig(), obs_dim=17, act_dim=6)
        >>> model.members, model.num_elites, len(model.layers)
        (7, 5, 2)
    """
    return GaussianEnsemble(
        obs_dim,
        act_dim,
        members=cfg.ensemble_size,
        elites=cfg.num_elites,
        hidden_layers=cfg.hidden_layers,
        hidden_size=cfg.hidden_size,
    ).to(device)


def make_model_trainer(
    cfg: ModelConfig, model: GaussianEnsemble, *, split_seed: int = 0
) -> EnsembleTrainer:
    """The ensemble trainer of a recipe's ``model`` section.

    Args:
        cfg: The ``model`` section.
        model: The ensemble to train.
        split_seed: Seed of the fixed holdout assignment (the run's seed).
    """
    return EnsembleTrainer(
        model,
        learning_rate=cfg.learning_rate,
        weight_decay=cfg.weight_decay,
        batch_size=cfg.batch_size,
        holdout_ratio=cfg.holdout_ratio,
        max_epochs=cfg.max_epochs,
        patience=cfg.patience,
        max_holdout=cfg.max_holdout,
        logvar_penalty=cfg.logvar_penalty,
        refit_steps=cfg.refit_steps,
        split=cfg.holdout_split,
        split_seed=split_seed,
    )


def make_sample_weights(
    cfg: ModelConfig, collected_at: torch.Tensor, change_step: int | None
) -> torch.Tensor:
    """Per-sample weights of ``D_real`` for a model fit, from ``model.weighting``.

    Args:
        cfg: The ``model`` section.
        collected_at: ``[N]`` global step at which each sample was collected.
        change_step: Global step of the last detected dynamics change, or ``None``.

    Examples:
        >>> cfg = ModelConfig(weighting="after_change", new_sample_weight=4.0)
        >>> make_sample_weights(cfg, torch.tensor([0, 10, 20]), change_step=10).tolist()
        [1.0, 4.0, 4.0]
    """
    return recency_weights(
        collected_at,
        scheme=cfg.weighting,
        change_step=change_step,
        new_weight=cfg.new_sample_weight,
        half_life=cfg.weight_half_life,
    )


def make_planner(
    cfg: PlannerConfig,
    model: GaussianEnsemble,
    low: torch.Tensor,
    high: torch.Tensor,
    *,
    act: ActionFn | None = None,
    sample: ActionFn | None = None,
    generator: torch.Generator | None = None,
) -> PlannerPolicy:
    """The planner policy of a recipe's ``planner`` section.

    Args:
        cfg: The ``planner`` section.
        model: The shared ensemble.
        low: Lower action bounds.
        high: Upper action bounds.
        act: Deterministic SAC policy (tensors), needed when ``cfg.prior == "sac"``.
        sample: Stochastic SAC policy, for ``cfg.prior_samples``.
        generator: RNG for the optimizer's samples.

    Examples:
        >>> model = GaussianEnsemble(3, 1, members=2, elites=2, hidden_size=8)
        >>> policy = make_planner(PlannerConfig(prior="zero", population=16, elites=4),
        ...                       model, -torch.ones(1), torch.ones(1))
        >>> policy.optimizer.population, policy.optimizer.horizon
        (16, 30)
    """
    optimizer = CEMOptimizer(
        cfg.horizon,
        low,
        high,
        population=cfg.population,
        elites=cfg.elites,
        iterations=cfg.iterations,
        momentum=cfg.momentum,
        init_std=cfg.init_std,
        noise_beta=cfg.noise_beta,
        population_decay=cfg.population_decay,
        keep_elites=cfg.keep_elites,
        warm_start=cfg.warm_start,
        result=cfg.result,
        generator=generator,
    )
    objective = ModelReturn(
        model,
        particles=cfg.particles,
        discount=cfg.discount,
        all_members=cfg.all_members,
        deterministic=cfg.deterministic,
        dtype=torch.bfloat16 if cfg.dtype == "bfloat16" else torch.float32,
        compile=cfg.compile,
    )
    if cfg.prior == "sac":
        if act is None:
            raise ValueError("make_planner: planner.prior is 'sac' but no SAC policy was given")
        prior: ZeroPrior | PolicyPrior = PolicyPrior(
            model, act, cfg.horizon, sample=sample, num_samples=cfg.prior_samples
        )
    else:
        prior = ZeroPrior()
    return PlannerPolicy(optimizer, objective, prior)
