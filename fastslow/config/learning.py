"""The ``model``, ``planner`` and ``sac`` sections: what learns and what plans."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from fastslow.config.fields import _f

#: Default gradient-step cap of a model refit (``model.refit_steps``); measured in
#: docs/model.md ("Bounded refits").
REFIT_STEPS = 500


@dataclass
class ModelConfig:
    """The shared probabilistic-ensemble dynamics model."""

    ensemble_size: int = _f(7, help="Ensemble members.", ge=1)
    num_elites: int = _f(5, help="Members kept as elites (best on holdout).", ge=1)
    hidden_layers: int = _f(2, help="Hidden layers per member.", paper="Sec. IV: 2", ge=1)
    hidden_size: int = _f(200, help="Units per hidden layer.", paper="Sec. IV: 200", ge=1)
    learning_rate: float = _f(1e-3, help="Adam learning rate.", gt=0)
    weight_decay: float = _f(5e-5, help="L2 weight decay.", ge=0)
    batch_size: int = _f(256, help="Minibatch size per member.", ge=1)
    holdout_ratio: float = _f(
        0.2, help="Share of D_real held out for early stopping.", ge=0, le=0.9
    )
    max_epochs: int = _f(100, help="Epoch cap per fit.", paper="Sec. IV-A: 100", ge=1)
    refit_steps: int | None = _f(
        REFIT_STEPS,
        help="Gradient-step cap of every model fit after the first (a refit on D_real "
        "grown by an episode starts from the last fit's weights; early stopping and "
        "max_epochs still apply); None: no cap. Default chosen by measurement "
        "(docs/model.md, benchmarks/refit_steps.py).",
        paper="Sec. IV-A: 100 epochs with early stopping per fit",
        ge=1,
    )
    patience: int = _f(5, help="Epochs without a > 1 % holdout improvement before stopping.", ge=1)
    holdout_split: Literal["fixed", "redrawn"] = _f(
        "fixed",
        help="`fixed`: each row of D_real is held out or trained on for good, so early "
        "stopping measures generalisation; `redrawn`: a fresh random holdout each fit "
        "(MBPO's split, and this library's before 2026-12-15; kept for comparisons).",
    )
    max_holdout: int = _f(
        5_000, help="Held-out rows scored per fit (a random subset of the holdout).", ge=1
    )
    logvar_penalty: float = _f(
        0.01, help="Weight of the soft log-variance bound term in the model loss.", ge=0
    )
    precision: Literal["float32", "bfloat16"] = _f(
        "float32",
        help="`bfloat16`: each model-fit minibatch's matmuls under torch.autocast, the "
        "input layer (normalised inputs) included; weights, Adam state, the output "
        "layer, NLL and holdout scoring stay float32. Pays only on a CPU with bf16 "
        "units; as accurate a model, learning curves within float32's at 10 seeds, "
        "below them at 3 (docs/model.md).",
    )
    propagation: Literal["random_member", "fixed_member", "mean"] = _f(
        "random_member",
        help="Rollout member choice: a random elite per step, one elite per particle, "
        "or the elites' mean.",
    )
    weighting: Literal["uniform", "after_change", "exponential"] = _f(
        "after_change",
        help="Per-sample weights of D_real in model fits: uniform, new_sample_weight for "
        "samples since the last change, or halving every weight_half_life steps of age.",
        paper="Sec. III: new samples weighted higher",
    )
    new_sample_weight: float = _f(
        5.0,
        help="Weight of samples since the last change (after_change); 1 = uniform.",
        paper="Sec. III (value not given; 5 is ours)",
        gt=0,
    )
    weight_half_life: float = _f(
        10_000.0,
        help="Age in real steps at which a sample's weight halves (exponential).",
        gt=0,
    )

    def _check(self) -> list[tuple[str, str]]:
        if self.num_elites > self.ensemble_size:
            return [
                (
                    "num_elites",
                    f"must be <= model.ensemble_size ({self.ensemble_size}), got {self.num_elites}",
                )
            ]
        return []


@dataclass
class PlannerConfig:
    """The CEM / iCEM planner (the slow system)."""

    horizon: int = _f(30, help="Planning horizon T in steps.", paper="Eq. 4", ge=1)
    population: int = _f(400, help="Candidate action sequences per iteration.", ge=1)
    elites: int = _f(64, help="Top candidates that refit the sampling distribution.", ge=1)
    iterations: int = _f(5, help="CEM iterations per action.", ge=1)
    discount: float = _f(
        1.0, help="Discount gamma of the planning objective.", paper="Eq. 4", gt=0, le=1
    )
    prior: Literal["zero", "sac"] = _f(
        "sac",
        help="Sampling mean: `zero` (plain CEM) or the SAC policy (SAC-adjusted). The "
        "planner-only agent has no SAC policy and needs `zero`.",
        paper="Sec. IV-C",
    )
    prior_samples: int = _f(
        0, help="Extra first-iteration candidates sampled from the SAC policy.", ge=0
    )
    momentum: float = _f(
        0.1,
        help="Weight of the old mean/std in each refit (0: plain CEM's full refit).",
        ge=0,
        le=0.99,
    )
    init_std: float = _f(
        0.5, help="Initial sampling std as a fraction of the action half-range.", gt=0
    )
    min_std: float = _f(
        0.0, help="Floor of the sampling std, a fraction of the action half-range (0: none).", ge=0
    )
    noise_beta: float = _f(
        0.0,
        help="Colored-noise exponent (0: white noise, plain CEM; iCEM: 2-4).",
        paper="ref. [4] (iCEM)",
        ge=0,
    )
    population_decay: float = _f(
        1.0, help="Population shrink factor per iteration (1: none; iCEM: 1.25).", ge=1
    )
    keep_elites: float = _f(
        0.0,
        help="Fraction of elites kept into the next iteration and step (iCEM: 0.3).",
        ge=0,
        le=1,
    )
    warm_start: bool = _f(True, help="Start each step from the previous plan shifted by one.")
    result: Literal["mean", "best"] = _f(
        "mean", help="Executed plan: the final sampling mean, or the best sample seen."
    )
    particles: int = _f(1, help="Particles per candidate per ensemble member.", ge=1)
    all_members: bool = _f(False, help="Evaluate every candidate on all members, not elites.")
    deterministic: bool = _f(
        False, help="Plan on the model's mean prediction instead of sampled particles."
    )
    dtype: Literal["float32", "bfloat16"] = _f(
        "float32", help="Precision of the model's network passes during planning."
    )
    compile: bool = _f(
        False, help="torch.compile the planning rollout (about a minute once; faster after)."
    )

    def _check(self) -> list[tuple[str, str]]:
        if self.elites > self.population:
            return [
                ("elites", f"must be <= planner.population ({self.population}), got {self.elites}")
            ]
        return []


@dataclass
class SACConfig:
    """Model-based SAC (the fast system), MBPO-style."""

    hidden_size: int = _f(256, help="Units per hidden layer of actor and critics.", ge=1)
    batch_size: int = _f(256, help="SAC minibatch size.", ge=1)
    gamma: float = _f(0.99, help="Discount factor.", gt=0, le=1)
    tau: float = _f(0.005, help="Soft target-update rate.", gt=0, le=1)
    learning_rate: float = _f(3e-4, help="Adam learning rate of actor, critics and alpha.", gt=0)
    rollout_length: int = _f(10, help="Model rollout length k.", paper="Sec. IV-A: 10", ge=1)
    rollouts_initial: int = _f(
        10_000,
        help="Model transitions written to D_art before SAC starts.",
        paper="Sec. IV-A: 10,000",
        ge=0,
    )
    rollouts_per_epoch: int = _f(
        5_000,
        help="Model transitions written to D_art per epoch (one epoch = one episode).",
        paper="Sec. IV-A: 5,000",
        ge=0,
    )
    hidden_layers: int = _f(2, help="Hidden layers of actor and critics.", ge=1)
    alpha_init: float = _f(1.0, help="Initial entropy coefficient (tuned automatically).", gt=0)
    model_based: bool = _f(
        True,
        help="Train on model rollouts (D_art, MBPO); false: model-free SAC on D_real.",
        paper="Sec. VI: model-based is more sample-efficient",
    )
    updates_per_step: int = _f(
        20,
        help="SAC updates per real step (MBPO: 20 on Hopper, 40 on HalfCheetah; model-free: 1).",
        ge=1,
    )
    real_ratio: float = _f(
        0.0,
        help="Share of each SAC batch drawn from D_real (paper: D_art only; MBPO 0.05).",
        paper="Sec. III: D_art exclusively",
        ge=0,
        le=1,
    )
    art_capacity: int = _f(
        100_000, help="Capacity of D_art; oldest rollouts are dropped first (FIFO).", ge=1
    )
    retrain_delay: int = _f(
        0,
        help="Real steps after a scheduled change during which only the model is refitted "
        "(SAC acts but does not train): the model adapts first.",
        paper="Sec. IV-B (Fig. 6): 2,500",
        ge=0,
    )
    fused: bool = _f(True, help="Fused Adam kernels for the SAC optimizers (one kernel per group).")
    compile: bool = _f(False, help="torch.compile the SAC loss.")
    loss: Literal["fast", "torchrl"] = _f(
        "fast",
        help="SAC loss module: `fast` (fastslow.sac.FastSACLoss, TorchRL's SACLoss on "
        "plain tensors, tested equal to it) or `torchrl` (TorchRL's SACLoss, the "
        "reference). Same parameters, initialisation and checkpoints.",
    )
    precision: Literal["float32", "bfloat16"] = _f(
        "float32",
        help="`bfloat16`: the SAC update's hidden-to-hidden matmuls under torch.autocast "
        "(weights, Adam state, the first and last layers and the losses stay float32); "
        "faster only on a CPU with bf16 units. An option, off by default: MBPO "
        "HalfCheetah learning curves within float32's at 10 seeds, below them at 3, "
        "one critic of 10 diverged (docs/sac.md). Needs sac.loss: fast.",
    )
    nan_check_every: int | None = _f(
        None,
        help="Read the SAC non-finite-loss flag every N updates (None: 1 on CPU, where "
        "no step is ever taken on a bad loss; 100 on CUDA, to avoid a host sync per "
        "update).",
        ge=1,
    )

    def _check(self) -> list[tuple[str, str]]:
        if self.precision == "bfloat16" and self.loss != "fast":
            return [
                (
                    "precision",
                    "bfloat16 needs sac.loss: fast (it keeps the first and last layers and "
                    f"losses in float32); got sac.loss: {self.loss}",
                )
            ]
        if self.precision == "bfloat16" and self.hidden_layers < 2:
            return [
                (
                    "precision",
                    "bfloat16 runs only the hidden-to-hidden matmuls in bfloat16, and "
                    f"sac.hidden_layers: {self.hidden_layers} has none; needs >= 2",
                )
            ]
        return []
