"""Typed recipes: YAML files that map onto dataclasses, with dotted overrides.

A recipe has one section per part of the system (``env``, ``agent``, ``model``,
``planner``, ``sac``, ``switching``, ``logging``, ``run``, ``checkpoint``). Every key has
a type, a default, a one-line meaning and, where the paper fixes it, the paper's value
and section. Loading is strict: unknown keys (with the closest valid key suggested), wrong
types and impossible values raise :class:`ConfigError` naming the file and the key.

Why not Hydra/OmegaConf: the recipes are small and flat, and we want each error to name
one file and one key with no interpolation chains to trace (DESIGN.md, principle 5).

Examples:
    >>> from fastslow.config import Config, apply_overrides, from_dict
    >>> cfg = from_dict(apply_overrides({}, ["agent.total_steps=500"]), source="<doc>")
    >>> cfg.agent.total_steps, cfg.env.name, cfg.env.max_episode_steps
    (500, 'HalfCheetah-v5', 250)
"""

from __future__ import annotations

import dataclasses
import difflib
import itertools
import math
import types
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

__all__ = [
    "AgentConfig",
    "CheckpointConfig",
    "Config",
    "ConfigError",
    "EnvConfig",
    "LearnedDetectorConfig",
    "LoggingConfig",
    "MBCDConfig",
    "ModelConfig",
    "PlannerConfig",
    "RunConfig",
    "SACConfig",
    "ShiftConfig",
    "SwitchingConfig",
    "WandbConfig",
    "apply_overrides",
    "from_dict",
    "load_config",
    "reference_markdown",
    "to_dict",
    "to_yaml",
]


class ConfigError(ValueError):
    """A recipe or override that cannot become a valid :class:`Config`.

    The message is one line that names the source (file and override), the dotted key
    and what was expected, so that a CLI can print it as it is.
    """


def _f(
    default: Any = dataclasses.MISSING,
    *,
    help: str,
    paper: str | None = None,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    factory: Any = dataclasses.MISSING,
) -> Any:
    """A dataclass field with its documentation and bounds in the metadata."""
    meta = {"help": help, "paper": paper, "ge": ge, "gt": gt, "le": le}
    if factory is not dataclasses.MISSING:
        return field(default_factory=factory, metadata=meta)
    return field(default=default, metadata=meta)


#: Default gradient-step cap of a model refit (``model.refit_steps``); measured in
#: docs/model.md ("Bounded refits").
REFIT_STEPS = 500


# --------------------------------------------------------------------------- sections
@dataclass
class ShiftConfig:
    """One scheduled change of the environment's physics.

    From global real-env step ``at_step`` on, each parameter that is set here takes
    its new value; parameters left unset keep theirs.
    """

    at_step: int = _f(0, help="Global real-env step from which the new values hold.", ge=0)
    gravity: float | None = _f(
        None, help="Gravity magnitude in m/s^2 (MuJoCo default 9.81).", paper="Sec. IV-B", gt=0
    )
    body_mass_scale: float | None = _f(
        None, help="Factor on every body's nominal mass and inertia.", gt=0
    )
    friction_scale: float | None = _f(
        None, help="Factor on every geom's nominal sliding friction.", ge=0
    )

    def changes(self) -> dict[str, float]:
        """The parameters this shift sets, by name."""
        return {
            name: value
            for name in ("gravity", "body_mass_scale", "friction_scale")
            if (value := getattr(self, name)) is not None
        }

    def _check(self) -> list[tuple[str, str]]:
        if not self.changes():
            return [
                ("", "a shift must set at least one of gravity, body_mass_scale, friction_scale")
            ]
        return []


@dataclass
class EnvConfig:
    """The real environment."""

    name: str = _f(
        "HalfCheetah-v5", help="Gymnasium environment id.", paper="Sec. IV (Half-Cheetah)"
    )
    max_episode_steps: int = _f(
        250, help="Episode length (StepCounter truncation).", paper="Sec. IV-A: 250", ge=1
    )
    shifts: list[ShiftConfig] = _f(
        factory=list,
        help="Dynamics changes on a schedule of global real-env steps, in increasing order.",
        paper="Sec. IV-B: gravity 9.81 -> another value",
    )

    def _check(self) -> list[tuple[str, str]]:
        import gymnasium as gym

        from fastslow.envs.toy import register

        register()  # fastslow/PointMass-v0
        errors: list[tuple[str, str]] = []
        if self.name not in gym.registry:
            close = difflib.get_close_matches(self.name, list(gym.registry), n=1, cutoff=0.6)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            errors.append(("name", f"unknown gymnasium environment {self.name!r}{hint}"))
        steps = [s.at_step for s in self.shifts]
        if any(b <= a for a, b in itertools.pairwise(steps)):
            errors.append(("shifts", f"at_step values must increase strictly, got {steps}"))
        return errors


@dataclass
class AgentConfig:
    """Which agent runs and its real-env budget."""

    kind: Literal["random", "planner", "sac", "fast_slow", "model_error"] = _f(
        "random",
        help="Agent loop to run. `random`: uniform random actions, the floor baseline; "
        "`planner`: the CEM planner on a model trained on D_real after each episode; "
        "`sac`: SAC, model-based (MBPO) or model-free (sac.model_based); `fast_slow`: "
        "Algorithm 1, SAC while stable, the planner after a detected change; "
        "`model_error`: the model's one-step error and bias on SAC vs random actions "
        "(Fig. 8; needs run.init_from).",
        paper="Sec. IV-A (Fig. 5), Sec. V (Fig. 8)",
    )
    buffer_size: int = _f(1_000_000, help="Capacity of D_real (real transitions).", ge=1)
    total_steps: int = _f(
        10_000, help="Real-env steps of the whole run.", paper="Fig. 7: 145,000", ge=1
    )
    eval_every: int = _f(
        2_500, help="Real-env steps between evaluations.", paper="Sec. IV-D: 2,500", ge=1
    )
    eval_episodes: int = _f(10, help="Episodes per evaluation.", paper="Sec. IV-D: 10", ge=1)
    planner_eval_batch: int = _f(
        5,
        help="Evaluation episodes of a planner policy run at once, as one batched env "
        "(one planning call per step for all of them); 1: one episode at a time. SAC "
        "evaluations always run one at a time.",
        ge=1,
    )
    random_steps: int = _f(
        7_500,
        help="Random-action burn-in steps before the model and SAC train.",
        paper="Sec. IV-A: 7,500",
        ge=0,
    )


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
        "faster only on a CPU with bf16 units. Measured, not adopted: on MBPO "
        "HalfCheetah its critic diverged on one of four seeds (docs/sac.md). Needs "
        "sac.loss: fast.",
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


@dataclass
class MBCDConfig:
    """MBCD's change detector (fastslow.switching.MBCDDetector; Alegre et al. 2021)."""

    threshold: float = _f(100.0, help="CUSUM threshold (MBCD on HalfCheetah: 100).", gt=0)
    num_stds: float = _f(
        2.0, help="The alternative's mean shift, in predictive standard deviations.", gt=0
    )
    max_std: float = _f(
        0.5,
        help="Novelty gate: evidence counts only where the members' predicted means "
        "disagree by less than this (norm of their std, env units).",
        gt=0,
    )
    min_steps: int = _f(
        5000, help="Evidence counts only after this many steps of the current context.", ge=0
    )


@dataclass
class LearnedDetectorConfig:
    """The episode-surprise CUSUM detector (fastslow.switching.EpisodeErrorDetector)."""

    drift: float = _f(
        0.5, help="CUSUM drift, in calibration standard deviations of episode means.", ge=0
    )
    min_threshold: float = _f(8.0, help="Lower bound of the CUSUM threshold.", gt=0)
    margin: float = _f(
        1.5,
        help="The threshold is margin x the largest excursion of the calibration episodes "
        "(or min_threshold if larger).",
        gt=0,
    )
    clip: float = _f(3.0, help="The most one episode adds to the statistic.", gt=0)


@dataclass
class BiasDetectorConfig:
    """The residual-bias CUSUM detector (fastslow.switching.BiasDetector)."""

    calibration_episodes: int = _f(
        10,
        help="Scored episodes that make the reference level: those before the newest "
        "`lag` earlier ones (so the first decision comes after calibration_episodes + lag "
        "scored episodes, and after each alarm again).",
        ge=2,
    )
    lag: int = _f(
        5,
        help="The newest earlier episodes kept out of the reference: it follows a learning "
        "agent's slow drift while a change, faster, accumulates.",
        ge=0,
    )
    gate: float = _f(
        1.0,
        help="A transition counts where the elites' disagreement over the noise they "
        "predict (mean epistemic / aleatoric variance) is below this.",
        gt=0,
    )
    min_share: float = _f(
        0.5, help="Episodes with a smaller share of gated transitions are skipped.", ge=0, le=1
    )
    drift: float = _f(
        2.0,
        help="CUSUM drift, in calibration standard deviations (chosen on the logged "
        "HalfCheetah evidence: benchmarks/bias_grid.py, docs/fast_slow.md).",
        ge=0,
    )
    min_threshold: float = _f(10.0, help="Lower bound of the CUSUM threshold.", gt=0)
    margin: float = _f(
        1.5,
        help="The threshold is margin x the largest excursion of the calibration episodes "
        "(or min_threshold if larger).",
        gt=0,
    )
    clip: float = _f(
        9.0,
        help="The most one episode adds to a CUSUM is clip - drift: with the defaults "
        "one episode never crosses min_threshold, two saturated ones do.",
        gt=0,
    )


@dataclass
class SwitchingConfig:
    """When to switch from fast to slow and back (Algorithm 1)."""

    detector: Literal["oracle", "learned", "mbcd", "bias"] = _f(
        "oracle",
        help="Change detector: `oracle` reads the env.shifts schedule (the paper's "
        "setting); `learned` runs a CUSUM on the model's mean surprise per episode "
        "(beyond the paper; fastslow.switching.EpisodeErrorDetector); `mbcd` is MBCD's "
        "likelihood-ratio CUSUM behind a novelty gate (fastslow.switching.MBCDDetector, "
        "the published baseline; its keys: switching.mbcd); `bias` runs per-dimension "
        "CUSUMs on each episode's novelty-gated mean signed residual (beyond the paper; "
        "fastslow.switching.BiasDetector; its keys: switching.bias).",
        paper="Sec. IV-D (oracle); Sec. VI names detection as open",
    )
    watch: list[Literal["learned", "mbcd", "bias", "evidence"]] = _f(
        factory=list,
        help="Detectors that only watch the training env, beside the agent's own, on any "
        "model-based agent: each scores every real transition with the agent's model, "
        "acts on nothing and logs watch/<name>/alarms, alarm_at and score per episode "
        "(fastslow.switching.DetectorWatch; how detectors are measured, "
        "docs/fast_slow.md). Each kind's settings are its own section's (switching.mbcd, "
        "switching.learned with switching.calibration_episodes, switching.bias). "
        "`evidence` never alarms: it logs each episode's mean signed residuals, novelty "
        "and surprise (fastslow.switching.EvidenceRecorder), to design detectors on.",
    )
    warm_start: bool = _f(
        True,
        help="A run that starts from another run's checkpoint (run.init_from) calibrates "
        "its learned detectors (the agent's and the watching ones; those it does not "
        "continue, switching.continue_detectors) on the held-out "
        "transitions of the restored D_real's last episodes, scored by the restored "
        "model, instead of on its own first episodes (which, in the Figs. 6-7 protocol, "
        "already follow the change). Needs model.holdout_split: fixed "
        "(fastslow.switching.warm; docs/fast_slow.md).",
    )
    continue_detectors: bool = _f(
        True,
        help="A run from run.init_from whose checkpoint holds a watching detector "
        "(the pretraining ran with switching.watch) continues it where it stood: the "
        "watcher of the same name, and the agent's own detector of the same kind, "
        "instead of a warm start; only where the detector's settings are the "
        "pretraining's (docs/fast_slow.md).",
    )
    mbcd: MBCDConfig = _f(factory=MBCDConfig, help="MBCD detector (switching.detector: mbcd).")
    bias: BiasDetectorConfig = _f(
        factory=BiasDetectorConfig, help="Residual-bias detector (switching.detector: bias)."
    )
    learned: LearnedDetectorConfig = _f(
        factory=LearnedDetectorConfig,
        help="Learned detector (switching.detector: learned); its calibration length is "
        "switching.calibration_episodes.",
    )
    calibration_episodes: int = _f(
        30,
        help="Learned detector: fast-mode episodes after the first model fit (and after "
        "each detected change) that calibrate the stationary surprise level; no "
        "change is flagged during them. A run from run.init_from continues the "
        "pretraining's calibrated detector of the same kind where it watched "
        "(switching.continue_detectors), else calibrates on the restored D_real's "
        "held-out past (switching.warm_start).",
        ge=2,
    )
    planner_steps: int = _f(
        10_000,
        help="Real steps the planner acts after a change (fixed budget).",
        paper="Sec. IV-D: 10,000",
        ge=0,
    )
    sac_burn_in: int = _f(
        2_500,
        help="Real steps after a change before SAC training resumes.",
        paper="Sec. IV-B/IV-D: 2,500",
        ge=0,
    )
    switch_back: list[Literal["budget", "return", "model_error"]] = _f(
        factory=lambda: ["budget"],
        help="Criteria for returning to fast: `budget` (planner_steps taken), `return` "
        "(planner eval return >= return_fraction x the pre-change return), `model_error` "
        "(one-step model error within error_tolerance of its pre-change level).",
        paper="Sec. III / IV-D",
    )
    combine: Literal["any", "all"] = _f(
        "any", help="Switch back when any (or all) of the switch_back criteria hold."
    )
    return_fraction: float = _f(
        0.9,
        help="Share of the pre-change eval return the planner must reach (`return`).",
        gt=0,
        le=2,
    )
    error_tolerance: float = _f(
        0.2,
        help="Relative excess over the pre-change model error still accepted (`model_error`).",
        ge=0,
    )

    def _check(self) -> list[tuple[str, str]]:
        if len(set(self.watch)) != len(self.watch):
            return [("watch", f"detectors repeat: {self.watch}")]
        if not self.switch_back:
            return [("switch_back", "name at least one criterion: budget, return, model_error")]
        if len(set(self.switch_back)) != len(self.switch_back):
            return [("switch_back", f"criteria repeat: {self.switch_back}")]
        return []


@dataclass
class WandbConfig:
    """Weights & Biases logging (off unless enabled; offline unless online is asked)."""

    enabled: bool = _f(False, help="Write a W&B run next to the metrics file.")
    mode: Literal["offline", "online"] = _f(
        "offline", help="`offline` never touches the network; `online` only if you say so."
    )
    project: str = _f("fastslow", help="W&B project.")
    entity: str | None = _f(None, help="W&B entity (team or user); None for your default.")
    group: str | None = _f(None, help="W&B group; None groups by recipe name.")
    tags: list[str] = _f(factory=list, help="W&B tags.")


@dataclass
class LoggingConfig:
    """Where and how a run records itself."""

    root_dir: str = _f("runs", help="Directory under which run directories are created.")
    run_name: str | None = _f(
        None, help="Run directory name; None gives <recipe>-s<seed>-<timestamp>."
    )
    progress: bool = _f(True, help="Show a progress bar on stderr.")
    wandb: WandbConfig = _f(factory=WandbConfig, help="Weights & Biases settings.")


@dataclass
class RunConfig:
    """Seed, device and threads."""

    seed: int = _f(0, help="Seeds torch, numpy, random and the envs.", ge=0)
    device: str = _f(
        "cpu",
        help="Torch device of the model, SAC, D_real, D_art and the planners (`cpu`, "
        "`cuda`, `cuda:1`, ...); the envs, their transforms and the collector stay on the "
        "CPU. A device this machine does not have is refused at load time.",
    )
    threads: int | None = _f(None, help="torch.set_num_threads; None keeps torch's default.", ge=1)
    init_from: str | None = _f(
        None,
        help="Start from another run's last good checkpoint (its run directory, or one "
        "checkpoint file), or from a packaged one (pretrained:NAME, or DIR/NAME.pt for "
        "one written with `fastslow package --out DIR`): the model, D_real, SAC (when "
        "both agents have one), the step count and the metrics so far are taken over; "
        "envs, planners and RNGs start fresh from run.seed. The shared pretraining of "
        "the paper's Figs. 6-8.",
        paper="Sec. IV-D: identical model and SAC policy at the change",
    )

    def _check(self) -> list[tuple[str, str]]:
        if not (self.device == "cpu" or self.device.startswith(("cuda", "mps", "xpu"))):
            return [
                (
                    "device",
                    f"expected 'cpu' or a torch device such as 'cuda:0', got {self.device!r}",
                )
            ]
        if self.device == "cpu":
            return []
        import torch

        kind, _, index = self.device.partition(":")
        backend = getattr(torch, kind, None)
        available = bool(backend is not None and backend.is_available())
        if not available:
            return [
                (
                    "device",
                    f"{self.device!r}: no {kind} device on this machine "
                    f"(torch.{kind}.is_available() is False); use run.device=cpu",
                )
            ]
        if index:
            count = int(getattr(backend, "device_count", lambda: 1)())
            if not index.isdigit() or int(index) >= count:
                return [
                    (
                        "device",
                        f"{self.device!r}: this machine has {count} {kind} device(s), "
                        f"{kind}:0 to {kind}:{count - 1}",
                    )
                ]
        return []


@dataclass
class CheckpointConfig:
    """When a run saves its whole state, and what a non-finite loss does."""

    every: int = _f(
        10_000,
        help="Save a checkpoint every this many real steps (at the end of the episode "
        "that crosses the mark) and at the end; 0 saves only at the end.",
        ge=0,
    )
    keep: int = _f(
        2, help="Checkpoints kept; older ones are deleted once a new one is whole.", ge=1
    )
    on_nan: Literal["stop", "rollback"] = _f(
        "stop",
        help="A non-finite model or SAC loss: `stop` the run with a message naming the "
        "component and step, or `rollback` to the last good checkpoint and go on with "
        "re-seeded randomness.",
    )
    max_rollbacks: int = _f(3, help="Rollbacks allowed before the run stops anyway.", ge=0)


@dataclass
class Config:
    """A whole recipe: one field per section."""

    env: EnvConfig = _f(factory=EnvConfig, help="The real environment.")
    agent: AgentConfig = _f(factory=AgentConfig, help="Which agent runs, and its budget.")
    model: ModelConfig = _f(factory=ModelConfig, help="The dynamics model.")
    planner: PlannerConfig = _f(factory=PlannerConfig, help="The planner.")
    sac: SACConfig = _f(factory=SACConfig, help="Model-based SAC.")
    switching: SwitchingConfig = _f(factory=SwitchingConfig, help="Fast/slow switching.")
    logging: LoggingConfig = _f(factory=LoggingConfig, help="Run directory and logging.")
    run: RunConfig = _f(factory=RunConfig, help="Seed and device.")
    checkpoint: CheckpointConfig = _f(
        factory=CheckpointConfig, help="Checkpoints, resume and non-finite losses."
    )

    def _check(self) -> list[tuple[str, str]]:
        total = self.agent.total_steps
        burn_in = self.run.init_from is None and self.agent.kind != "random"
        if burn_in and self.agent.random_steps > total:
            return [
                (
                    "agent.random_steps",
                    f"must be <= agent.total_steps ({total}), got {self.agent.random_steps}: "
                    "the run would end inside its random burn-in",
                )
            ]
        late = [(i, s.at_step) for i, s in enumerate(self.env.shifts) if s.at_step >= total]
        if late:
            i, at = late[0]
            return [
                (
                    f"env.shifts[{i}].at_step",
                    f"must be < agent.total_steps ({total}), got {at}: the shift would "
                    "never happen; lengthen the run or drop the shift",
                )
            ]
        if self.agent.kind == "model_error" and self.run.init_from is None:
            return [
                (
                    "run.init_from",
                    "agent.kind: model_error measures a trained model; name the run to "
                    "measure (run.init_from=RUN_DIR)",
                )
            ]
        if self.agent.kind == "planner" and self.planner.prior == "sac":
            return [
                (
                    "planner.prior",
                    "the planner-only agent has no SAC policy to centre on; "
                    "set planner.prior: zero",
                )
            ]
        model_free = self.agent.kind == "sac" and not self.sac.model_based
        if self.switching.watch and (self.agent.kind in ("random", "model_error") or model_free):
            what = "model-free SAC" if model_free else f"agent.kind {self.agent.kind!r}"
            return [
                (
                    "switching.watch",
                    f"{what} fits no dynamics model for detectors to read, or does not "
                    "learn; watch from a model-based agent (sac, planner, fast_slow)",
                )
            ]
        return []


# ------------------------------------------------------------------------- conversion
_TYPE_WORDS = {bool: "a boolean", int: "an integer", float: "a number", str: "a string"}


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if tp in _TYPE_WORDS:
        return _TYPE_WORDS[tp]
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(tp))
    if origin in (typing.Union, types.UnionType):
        return " or ".join(
            "null" if a is type(None) else _type_name(a) for a in typing.get_args(tp)
        )
    if origin is list:
        return f"a list of {_type_name(typing.get_args(tp)[0])}"
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return f"a mapping ({tp.__name__})"
    return str(tp)


def _got(value: Any) -> str:
    text = repr(value)
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{text} ({type(value).__name__})"


class _Fail(Exception):
    def __init__(self, path: str, message: str):
        super().__init__(message)
        self.path = path
        self.message = message


def _number_from_str(value: str) -> float | None:
    # PyYAML reads YAML 1.1, where `1e-3` and `1e5` are strings: accept them as numbers.
    try:
        number = float(value.replace("_", ""))
    except ValueError:
        return None
    return number


def _convert(value: Any, tp: Any, path: str) -> Any:
    origin = typing.get_origin(tp)
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return _build(tp, value, path)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(value, arg, path)
            except _Fail:
                pass
        raise _Fail(path, f"expected {_type_name(tp)}, got {_got(value)}")
    if origin is Literal:
        allowed = typing.get_args(tp)
        if value not in allowed:
            hint = ""
            if isinstance(value, str):
                close = difflib.get_close_matches(value, [str(a) for a in allowed], n=1)
                hint = f"; did you mean {close[0]!r}?" if close else ""
            raise _Fail(path, f"expected {_type_name(tp)}, got {_got(value)}{hint}")
        return value
    if origin is list:
        if not isinstance(value, list):
            raise _Fail(path, f"expected {_type_name(tp)}, got {_got(value)}")
        (item_tp,) = typing.get_args(tp)
        return [_convert(v, item_tp, f"{path}[{i}]") for i, v in enumerate(value)]
    if tp is bool:
        if not isinstance(value, bool):
            raise _Fail(path, f"expected a boolean (true/false), got {_got(value)}")
        return value
    if tp is int:
        if isinstance(value, bool):
            raise _Fail(path, f"expected an integer, got {_got(value)}")
        number = _number_from_str(value) if isinstance(value, str) else value
        if isinstance(number, float) and number.is_integer() and abs(number) < 2**62:
            return int(number)
        if isinstance(number, int):
            return number
        raise _Fail(path, f"expected an integer, got {_got(value)}")
    if tp is float:
        if isinstance(value, bool):
            raise _Fail(path, f"expected a number, got {_got(value)}")
        number = _number_from_str(value) if isinstance(value, str) else value
        if isinstance(number, (int, float)) and math.isfinite(number):
            return float(number)
        raise _Fail(path, f"expected a finite number, got {_got(value)}")
    if tp is str:
        if not isinstance(value, str):
            raise _Fail(path, f"expected a string, got {_got(value)}")
        return value
    raise TypeError(f"unsupported config type {tp!r} at {path}")  # a bug in a dataclass


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _all_keys(cls: type, prefix: str = "") -> list[str]:
    out = []
    for f in dataclasses.fields(cls):
        tp = typing.get_type_hints(cls)[f.name]
        key = _join(prefix, f.name)
        out.append(key)
        if isinstance(tp, type) and dataclasses.is_dataclass(tp):
            out.extend(_all_keys(tp, key))
    return out


def _build(cls: type, raw: Any, path: str) -> Any:
    if raw is None:
        raw = {}
    if not isinstance(raw, Mapping):
        raise _Fail(path or "<top>", f"expected {_type_name(cls)}, got {_got(raw)}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in raw.items():
        shown = key if isinstance(key, str) and key.isprintable() and key else repr(key)
        key_path = _join(path, shown)
        if key not in fields:
            names = list(fields)
            close = difflib.get_close_matches(shown, names, n=1, cutoff=0.5)
            if not close:  # a key in the wrong section: look through the whole tree
                root = _all_keys(Config)
                close = difflib.get_close_matches(key_path, root, n=1, cutoff=0.6)
                hint = f"; did you mean {close[0]!r}?" if close else ""
            else:
                hint = f"; did you mean {_join(path, close[0])!r}?"
            section = f"'{path}'" if path else "the recipe"
            raise _Fail(key_path, f"unknown key in {section}{hint} (valid: {', '.join(names)})")
        kwargs[key] = _convert(value, hints[key], key_path)
    obj = cls(**kwargs)
    for f in dataclasses.fields(cls):
        value = getattr(obj, f.name)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            _check_bounds(value, f.metadata, _join(path, f.name))
    if hasattr(obj, "_check"):
        for key, message in obj._check():
            raise _Fail(_join(path, key) if key else path, message)
    return obj


def _check_bounds(value: float, meta: Mapping[str, Any], path: str) -> None:
    if meta.get("ge") is not None and value < meta["ge"]:
        raise _Fail(path, f"must be >= {meta['ge']}, got {value}")
    if meta.get("gt") is not None and value <= meta["gt"]:
        raise _Fail(path, f"must be > {meta['gt']}, got {value}")
    if meta.get("le") is not None and value > meta["le"]:
        raise _Fail(path, f"must be <= {meta['le']}, got {value}")


def from_dict(raw: object, source: str = "<dict>") -> Config:
    """Build and validate a :class:`Config` from plain data (a parsed recipe).

    Args:
        raw: A mapping of sections, as ``yaml.safe_load`` returns it; ``None`` is empty.
            Anything else is a :class:`ConfigError` naming what it got.
        source: What to name in error messages (a file, or a file with overrides).

    Returns:
        The validated config.

    Raises:
        ConfigError: On an unknown key, a wrong type or an impossible value.
    """
    try:
        return _build(Config, raw, "")
    except _Fail as fail:
        raise ConfigError(f"{source}: {fail.path}: {fail.message}") from None


def to_dict(cfg: Config) -> dict[str, Any]:
    """The config as plain data, ready for YAML, JSON or W&B."""
    return dataclasses.asdict(cfg)


def to_yaml(cfg: Config) -> str:
    """The resolved config as a YAML recipe that :func:`load_config` reads back."""
    return yaml.safe_dump(to_dict(cfg), sort_keys=False)


# -------------------------------------------------------------------------- overrides
def _parse_override(text: str) -> tuple[list[str], Any]:
    if "=" not in text:
        raise ConfigError(f"override {text!r}: expected KEY=VALUE, e.g. agent.total_steps=500")
    key, _, value_text = text.partition("=")
    parts = key.strip().split(".")
    if not key.strip() or any(not p for p in parts):
        raise ConfigError(f"override {text!r}: malformed key {key!r}")
    try:
        value = yaml.safe_load(value_text) if value_text.strip() else None
    except yaml.YAMLError as exc:
        raise ConfigError(
            f"override {text!r}: value is not valid YAML: {str(exc).splitlines()[0]}"
        ) from None
    return parts, value


def apply_overrides(raw: Mapping[str, Any] | None, overrides: Sequence[str]) -> dict[str, Any]:
    """Apply ``key.sub=value`` overrides to a parsed recipe (a copy; the input is kept).

    Values are read as YAML (``true``, ``3``, ``1e-3``, ``[1, 2]``, ``null``). A numeric
    part indexes a list: ``env.shifts.0.gravity=5.0``.

    Args:
        raw: The parsed recipe (a mapping, or ``None`` for an empty one).
        overrides: Strings of the form ``a.b.c=value``.

    Returns:
        A new nested dict with the overrides applied.

    Raises:
        ConfigError: On a malformed override or one that walks through a non-mapping.
    """
    import copy

    data = copy.deepcopy(dict(raw or {}))
    for text in overrides:
        parts, value = _parse_override(text)
        node: Any = data
        for i, part in enumerate(parts):
            last = i == len(parts) - 1
            if isinstance(node, list):
                if not part.isdigit() or int(part) >= len(node):
                    raise ConfigError(
                        f"override {text!r}: {'.'.join(parts[: i + 1])!r}: "
                        f"expected a list index below {len(node)}"
                    )
                if last:
                    node[int(part)] = value
                else:
                    node = node[int(part)]
            elif isinstance(node, dict):
                if last:
                    node[part] = value
                else:
                    if node.get(part) is None:
                        node[part] = {}
                    node = node[part]
            else:
                raise ConfigError(
                    f"override {text!r}: {'.'.join(parts[:i])!r} is {_got(node)}, not a mapping"
                )
    return data


# ------------------------------------------------------------------------------ files
class _UniqueKeyLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a key given twice in one mapping.

    PyYAML keeps the last of two equal keys silently, so a recipe with two ``agent:``
    sections runs with half of what it says. Keys brought in by a ``<<`` merge may be
    overridden, as YAML allows.
    """

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: dict[Any, Any] = {}
        lo, hi = node.start_mark.index, node.end_mark.index
        for key_node, _ in node.value:
            mark = key_node.start_mark
            if key_node.tag == "tag:yaml.org,2002:merge" or not lo <= mark.index <= hi:
                continue  # a merge, or a key a merge brought in from elsewhere
            key = self.construct_object(key_node, deep=True)
            try:
                first = seen.setdefault(key, mark)
            except TypeError:  # an unhashable key: the base class reports it
                continue
            if first is not mark:
                raise yaml.constructor.ConstructorError(
                    None,
                    None,
                    f"duplicate key {key!r} (first given at line {first.line + 1})",
                    mark,
                )
        return super().construct_mapping(node, deep=deep)


def read_recipe(path: str | Path) -> dict[str, Any]:
    """Read a recipe file into plain data, with one-line errors for missing or bad files.

    Args:
        path: The recipe's path.

    Returns:
        The parsed mapping (empty for an empty file).

    Raises:
        ConfigError: If the file is missing, unreadable, not YAML or not a mapping.
    """
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"{path}: recipe file not found")
    if path.is_dir():
        raise ConfigError(f"{path}: is a directory, expected a recipe YAML file")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read recipe: {exc}") from None
    try:
        raw = yaml.load(text, Loader=_UniqueKeyLoader)  # a SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f":{mark.line + 1}:{mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{path}{where}: malformed YAML: {problem}") from None
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: expected a mapping of sections at the top, got {_got(raw)}")
    return raw


def load_config(path: str | Path, overrides: Sequence[str] = ()) -> Config:
    """Load a recipe, apply dotted overrides and validate.

    The overrides are applied together to the file, and the result is validated (so
    ``model.ensemble_size=3 model.num_elites=2`` is fine in either order, and an
    override may repair what the file alone gets wrong). An error is blamed on the
    override that set the offending key, on the file where the file alone fails at the
    same key, or on the overrides as a whole for a cross-key check.

    Args:
        path: The recipe YAML file.
        overrides: ``key.sub=value`` strings applied in order.

    Returns:
        The resolved, validated config.

    Raises:
        ConfigError: With a one-line message naming the file, the override and the key.
    """
    raw = read_recipe(path)
    if not overrides:
        return from_dict(raw, source=str(path))
    for text in overrides:  # malformed overrides first, each by name
        try:
            apply_overrides(raw, [text])
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from None
    try:
        applied = apply_overrides(raw, overrides)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    try:
        return _build(Config, applied, "")
    except _Fail as fail:
        blame = [
            t
            for t in overrides
            if _override_path(t) == fail.path
            or fail.path.startswith(_override_path(t) + ".")
            or fail.path.startswith(_override_path(t) + "[")
            or _override_path(t).startswith(fail.path + ".")
        ]
        if blame:
            source = f"{path} (override {blame[-1]!r})"
        elif _fails_at(raw) == fail.path:  # the file's own mistake
            source = str(path)
        else:
            source = f"{path} (with overrides {' '.join(overrides)})"
        raise ConfigError(f"{source}: {fail.path}: {fail.message}") from None


def _fails_at(raw: Any) -> str | None:
    """The key at which ``raw`` alone fails validation, or None if it is valid."""
    try:
        _build(Config, raw, "")
    except _Fail as fail:
        return fail.path
    return None


def _override_path(text: str) -> str:
    """``env.shifts.0.gravity=5`` -> ``env.shifts[0].gravity`` (the error-path spelling)."""
    out = ""
    for part in text.partition("=")[0].strip().split("."):
        out = f"{out}[{part}]" if part.isdigit() else _join(out, part)
    return out


# -------------------------------------------------------------------------- reference
def _default_text(f: dataclasses.Field) -> str:
    if f.default is not dataclasses.MISSING:
        value = f.default
    elif f.default_factory is not dataclasses.MISSING:
        value = f.default_factory()
        if dataclasses.is_dataclass(value):
            return "(section)"
    else:
        return "(required)"
    return (
        "`"
        + yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("...").strip()
        + "`"
    )


def _tp_text(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin is Literal:
        return " \\| ".join(f"`{a}`" for a in typing.get_args(tp))
    if origin in (typing.Union, types.UnionType):
        return " \\| ".join("null" if a is type(None) else _tp_text(a) for a in typing.get_args(tp))
    if origin is list:
        return f"list[{_tp_text(typing.get_args(tp)[0])}]"
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return tp.__name__
    return getattr(tp, "__name__", str(tp))


def _bounds_text(meta: Mapping[str, Any]) -> str:
    parts = []
    if meta.get("gt") is not None:
        parts.append(f"> {meta['gt']}")
    if meta.get("ge") is not None:
        parts.append(f">= {meta['ge']}")
    if meta.get("le") is not None:
        parts.append(f"<= {meta['le']}")
    return ", ".join(parts)


def reference_markdown() -> str:
    """Markdown tables of every recipe key: type, default, meaning, paper source.

    ``docs/recipes.md`` holds this text between markers; a test keeps them in step.

    Returns:
        The reference as Markdown.
    """
    lines: list[str] = []

    def section(cls: type, prefix: str) -> None:
        hints = typing.get_type_hints(cls)
        lines.append(f"### `{prefix}`" if prefix else "### top level")
        lines.append("")
        doc = (cls.__doc__ or "").strip().splitlines()[0]
        lines.append(doc)
        lines.append("")
        lines.append("| key | type | default | bounds | meaning | paper |")
        lines.append("| --- | --- | --- | --- | --- | --- |")
        nested: list[tuple[type, str]] = []
        for f in dataclasses.fields(cls):
            tp = hints[f.name]
            key = _join(prefix, f.name)
            row = [
                f"`{key}`",
                _tp_text(tp),
                _default_text(f),
                _bounds_text(f.metadata),
                f.metadata["help"],
                f.metadata.get("paper") or "",
            ]
            lines.append("| " + " | ".join(row) + " |")
            if isinstance(tp, type) and dataclasses.is_dataclass(tp):
                nested.append((tp, key))
            elif typing.get_origin(tp) is list and dataclasses.is_dataclass(typing.get_args(tp)[0]):
                nested.append((typing.get_args(tp)[0], key + "[]"))
        lines.append("")
        for sub, key in nested:
            section(sub, key)

    for f in dataclasses.fields(Config):
        section(typing.get_type_hints(Config)[f.name], f.name)
    return "\n".join(lines).rstrip() + "\n"
