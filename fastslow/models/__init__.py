"""The shared dynamics model: probabilistic ensemble, weighted trainer, model env."""

from fastslow.models.diagnostics import episode_error, model_error_by_source, plot_model_error
from fastslow.models.ensemble import (
    EnsembleLinear,
    FoldedMeanModel,
    GaussianEnsemble,
    Propagation,
    WeightsVersion,
)
from fastslow.models.model_env import ModelEnv
from fastslow.models.module import DynamicsModule
from fastslow.models.trainer import EnsembleTrainer, FitResult, transitions
from fastslow.models.weights import SampleWeighting, Weighting, recency_weights

__all__ = [
    "DynamicsModule",
    "EnsembleLinear",
    "EnsembleTrainer",
    "FitResult",
    "FoldedMeanModel",
    "GaussianEnsemble",
    "ModelEnv",
    "Propagation",
    "SampleWeighting",
    "Weighting",
    "WeightsVersion",
    "episode_error",
    "model_error_by_source",
    "plot_model_error",
    "recency_weights",
    "transitions",
]
