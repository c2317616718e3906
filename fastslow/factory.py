"""The one place where recipe sections become objects.

Components take plain typed arguments; these functions read a config section and call
them, so a reader can trace every key to the argument it sets.
"""

from __future__ import annotations

import torch

from fastslow.config import ModelConfig
from fastslow.models import EnsembleTrainer, GaussianEnsemble

__all__ = ["make_model", "make_model_trainer"]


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


def make_model_trainer(cfg: ModelConfig, model: GaussianEnsemble) -> EnsembleTrainer:
    """The ensemble trainer of a recipe's ``model`` section."""
    return EnsembleTrainer(
        model,
        learning_rate=cfg.learning_rate,
        weight_decay=cfg.weight_decay,
        batch_size=cfg.batch_size,
        holdout_ratio=cfg.holdout_ratio,
        max_epochs=cfg.max_epochs,
        patience=cfg.patience,
    )
