"""Recipe -> agent: the one place where a config's sections become an agent's parts.

Every tunable argument of every component has one home: its recipe key, which holds
the default and the bounds (:mod:`fastslow.config`). :data:`WIRING` says, component by
component, which recipe key sets which argument; :func:`construct` calls a component
with them. The components' own defaults are the recipe's (a test holds them equal), so
a user who builds a component by hand gets what a recipe gets. The agents take only
components and plain settings, so a user's own pipeline can build them by hand
(``docs/tutorial.md``); :func:`build_agent` does it from a recipe.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, TypeVar

import torch
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from fastslow import keys
from fastslow.agents import (
    AgentBase,
    FastSlowAgent,
    MBPOLearner,
    MBPOModel,
    MBPOSchedule,
    ModelErrorProbe,
    PlannerAgent,
    RandomAgent,
    SACAgent,
    make_real_buffer,
)
from fastslow.config import Config
from fastslow.models import EnsembleTrainer, GaussianEnsemble, SampleWeighting
from fastslow.planners import (
    CEMOptimizer,
    ModelReturn,
    PlannerPolicy,
    PolicyPrior,
    ZeroPrior,
)
from fastslow.sac import SACModules, SACUpdate, done_fn_for, make_sac
from fastslow.switching import EpisodeErrorDetector, MBCDDetector, OracleDetector, SwitchBack
from fastslow.switching.bias import BiasDetector
from fastslow.switching.detectors import DetectorTransform
from fastslow.switching.evidence import EvidenceRecorder
from fastslow.switching.persistence import PersistenceDetector
from fastslow.switching.rescored import RescoredDetector
from fastslow.switching.watch import DetectorWatch
from fastslow.timing import Stopwatch

if TYPE_CHECKING:
    from fastslow.experiments.loop import RealEnvs

__all__ = ["CONVERT", "WIRING", "build_agent", "construct", "make_learner", "make_planner"]

T = TypeVar("T")

#: component -> {argument: recipe key}. Arguments not named here are plumbing the
#: builder passes itself (shapes, bounds, the model, generators, timers).
WIRING: dict[Callable[..., Any], dict[str, str]] = {
    GaussianEnsemble: {
        "members": "model.ensemble_size",
        "elites": "model.num_elites",
        "hidden_layers": "model.hidden_layers",
        "hidden_size": "model.hidden_size",
    },
    EnsembleTrainer: {
        "learning_rate": "model.learning_rate",
        "weight_decay": "model.weight_decay",
        "batch_size": "model.batch_size",
        "holdout_ratio": "model.holdout_ratio",
        "max_epochs": "model.max_epochs",
        "patience": "model.patience",
        "max_holdout": "model.max_holdout",
        "logvar_penalty": "model.logvar_penalty",
        "refit_steps": "model.refit_steps",
        "split": "model.holdout_split",
        "autocast": "model.precision",
    },
    SampleWeighting: {
        "scheme": "model.weighting",
        "new_weight": "model.new_sample_weight",
        "half_life": "model.weight_half_life",
    },
    MBPOModel: {"propagation": "model.propagation"},
    CEMOptimizer: {
        "horizon": "planner.horizon",
        "population": "planner.population",
        "elites": "planner.elites",
        "iterations": "planner.iterations",
        "momentum": "planner.momentum",
        "init_std": "planner.init_std",
        "min_std": "planner.min_std",
        "noise_beta": "planner.noise_beta",
        "population_decay": "planner.population_decay",
        "keep_elites": "planner.keep_elites",
        "warm_start": "planner.warm_start",
        "result": "planner.result",
    },
    ModelReturn: {
        "particles": "planner.particles",
        "discount": "planner.discount",
        "all_members": "planner.all_members",
        "deterministic": "planner.deterministic",
        "dtype": "planner.dtype",
        "compile": "planner.compile",
    },
    PolicyPrior: {"horizon": "planner.horizon", "num_samples": "planner.prior_samples"},
    make_sac: {
        "hidden_size": "sac.hidden_size",
        "hidden_layers": "sac.hidden_layers",
        "gamma": "sac.gamma",
        "tau": "sac.tau",
        "alpha_init": "sac.alpha_init",
        "loss": "sac.loss",
    },
    SACUpdate: {
        "learning_rate": "sac.learning_rate",
        "fused": "sac.fused",
        "compile": "sac.compile",
        "nan_check_every": "sac.nan_check_every",
        "autocast": "sac.precision",
    },
    MBPOSchedule: {
        "batch_size": "sac.batch_size",
        "real_ratio": "sac.real_ratio",
        "rollout_length": "sac.rollout_length",
        "rollouts_initial": "sac.rollouts_initial",
        "rollouts_per_epoch": "sac.rollouts_per_epoch",
    },
    MBCDDetector: {
        "threshold": "switching.mbcd.threshold",
        "num_stds": "switching.mbcd.num_stds",
        "max_std": "switching.mbcd.max_std",
        "min_steps": "switching.mbcd.min_steps",
    },
    BiasDetector: {
        "calibration_episodes": "switching.bias.calibration_episodes",
        "lag": "switching.bias.lag",
        "gate": "switching.bias.gate",
        "min_share": "switching.bias.min_share",
        "drift": "switching.bias.drift",
        "min_threshold": "switching.bias.min_threshold",
        "margin": "switching.bias.margin",
        "clip": "switching.bias.clip",
    },
    PersistenceDetector: {
        "calibration_episodes": "switching.persistent.calibration_episodes",
        "lag": "switching.persistent.lag",
        "gate": "switching.persistent.gate",
        "min_share": "switching.persistent.min_share",
        "threshold": "switching.persistent.threshold",
    },
    RescoredDetector: {
        "calibration_episodes": "switching.rescored.calibration_episodes",
        "gate": "switching.rescored.gate",
        "min_share": "switching.rescored.min_share",
        "min_reference": "switching.rescored.min_reference",
        "threshold": "switching.rescored.threshold",
        "calibration_decisions": "switching.rescored.calibration_decisions",
        "margin": "switching.rescored.margin",
        "support_quantile": "switching.rescored.support_quantile",
        "support_stride": "switching.rescored.support_stride",
        "support_min_share": "switching.rescored.support_min_share",
        "support_episodes": "switching.rescored.support_episodes",
        "match_neighbours": "switching.rescored.match_neighbours",
        "match_stride": "switching.rescored.match_stride",
    },
    EpisodeErrorDetector: {
        "calibration_episodes": "switching.calibration_episodes",
        "drift": "switching.learned.drift",
        "min_threshold": "switching.learned.min_threshold",
        "margin": "switching.learned.margin",
        "clip": "switching.learned.clip",
    },
    SwitchBack: {
        "criteria": "switching.switch_back",
        "combine": "switching.combine",
        "planner_steps": "switching.planner_steps",
        "return_fraction": "switching.return_fraction",
        "error_tolerance": "switching.error_tolerance",
    },
    SACAgent: {
        "random_steps": "agent.random_steps",
        "updates_per_step": "sac.updates_per_step",
        "retrain_delay": "sac.retrain_delay",
    },
    FastSlowAgent: {
        "random_steps": "agent.random_steps",
        "updates_per_step": "sac.updates_per_step",
        "sac_burn_in": "switching.sac_burn_in",
    },
    PlannerAgent: {"random_steps": "agent.random_steps"},
    ModelErrorProbe: {"episodes": "agent.eval_episodes"},
}

#: recipe key -> how its value becomes the argument (where the types differ).
CONVERT: dict[str, Callable[[Any], Any]] = {
    "planner.dtype": lambda v: torch.bfloat16 if v == "bfloat16" else torch.float32,
    "sac.precision": lambda v: torch.bfloat16 if v == "bfloat16" else None,
    "model.precision": lambda v: torch.bfloat16 if v == "bfloat16" else None,
    "switching.switch_back": list,
}


def recipe_value(cfg: Config, key: str) -> Any:
    """The value of a dotted recipe key, converted for its component (:data:`CONVERT`)."""
    obj: Any = cfg
    for part in key.split("."):
        obj = getattr(obj, part)
    return CONVERT[key](obj) if key in CONVERT else obj


def construct(cfg: Config, component: Callable[..., T], *args: Any, **given: Any) -> T:
    """Call ``component`` with its recipe-set arguments (:data:`WIRING`) and ``given``.

    Examples:
        >>> model = construct(Config(), GaussianEnsemble, 17, 6)
        >>> model.members, model.num_elites, len(model.layers)
        (7, 5, 2)
    """
    wired = {a: recipe_value(cfg, k) for a, k in WIRING[component].items() if a not in given}
    return component(*args, **wired, **given)


def make_planner(
    cfg: Config,
    model: GaussianEnsemble,
    low: torch.Tensor,
    high: torch.Tensor,
    *,
    sac: SACModules | None = None,
    generator: torch.Generator | None = None,
) -> PlannerPolicy:
    """The planner policy of a recipe's ``planner`` section on ``model``.

    Args:
        cfg: The resolved config.
        model: The shared ensemble.
        low: Lower action bounds.
        high: Upper action bounds.
        sac: The SAC modules, needed when ``planner.prior`` is ``sac``.
        generator: RNG for the optimizer's samples.

    Raises:
        ValueError: If ``planner.prior`` is ``sac`` and no SAC is given.

    Examples:
        >>> from fastslow.config import from_dict
        >>> model = GaussianEnsemble(3, 1, members=2, elites=2, hidden_size=8)
        >>> cfg = from_dict({"planner": {"prior": "zero", "population": 16, "elites": 4}})
        >>> policy = make_planner(cfg, model, -torch.ones(1), torch.ones(1))
        >>> policy.optimizer.population, policy.optimizer.horizon
        (16, 30)
    """
    device = model.in_mean.device  # the bounds go where the model is
    optimizer = construct(
        cfg, CEMOptimizer, low=low.to(device), high=high.to(device), generator=generator
    )
    objective = construct(cfg, ModelReturn, model)
    if cfg.planner.prior == "sac":
        if sac is None:
            raise ValueError("make_planner: planner.prior is 'sac' but no SAC policy was given")
        prior: ZeroPrior | PolicyPrior = construct(
            cfg, PolicyPrior, model, sac.act, sample=sac.sample
        )
    else:
        prior = ZeroPrior()
    return PlannerPolicy(optimizer, objective, prior)


def make_learner(cfg: Config, envs: RealEnvs, *, model_based: bool) -> MBPOLearner:
    """SAC, ``D_real`` and (model-based) the model, its trainer and ``D_art``.

    Built in this order (each draws its initial weights from the global RNG): SAC, its
    update, ``D_real``, the model, its trainer, ``D_art``; each on ``run.device`` (the
    weights are drawn on the CPU and moved, so they are the same on every device).
    """
    low, high = envs.bounds
    device = torch.device(cfg.run.device)
    obs_dim = envs.env.observation_spec[keys.OBSERVATION].shape[-1]
    sac = construct(cfg, make_sac, obs_dim, low, high)  # drawn by the CPU RNG, as on the CPU
    if device.type != "cpu":  # the same weights on the device (.to() would part FastSACLoss's
        on_device = construct(cfg, make_sac, obs_dim, low, high, device=device)  # shared ones)
        on_device.loss.load_state_dict(sac.loss.state_dict())
        sac = on_device
    update = construct(cfg, SACUpdate, sac)
    d_real = make_real_buffer(cfg.agent.buffer_size, device=device)
    mbpo = None
    if model_based:
        model = construct(cfg, GaussianEnsemble, obs_dim, low.numel()).to(device)
        mbpo = construct(
            cfg,
            MBPOModel,
            model=model,
            trainer=construct(cfg, EnsembleTrainer, model, split_seed=cfg.run.seed),
            d_art=TensorDictReplayBuffer(
                storage=LazyTensorStorage(cfg.sac.art_capacity, device=device)
            ),
            done_fn=done_fn_for(cfg.env.name),
            weights=construct(cfg, SampleWeighting),
        )
    schedule = construct(cfg, MBPOSchedule)
    return MBPOLearner(sac, update, d_real, mbpo, schedule=schedule, seed=cfg.run.seed)


def make_detector(cfg: Config, kind: str | None = None) -> DetectorTransform:
    """The change detector ``kind`` (default ``switching.detector``), from the recipe."""
    kind = cfg.switching.detector if kind is None else kind
    if kind == "oracle":
        return OracleDetector()
    if kind == "evidence":
        return EvidenceRecorder()
    if kind == "mbcd":
        return construct(cfg, MBCDDetector)
    if kind == "bias":
        return construct(cfg, BiasDetector)
    if kind == "persistent":
        return construct(cfg, PersistenceDetector)
    if kind == "rescored":
        return construct(cfg, RescoredDetector)
    return construct(cfg, EpisodeErrorDetector)


def make_watch(cfg: Config, envs: RealEnvs) -> DetectorWatch | None:
    """``switching.watch``'s detectors, appended to the training env (None if empty)."""
    if not cfg.switching.watch:
        return None
    watch = DetectorWatch({kind: make_detector(cfg, kind) for kind in cfg.switching.watch})
    for det in watch:
        envs.env.append_transform(det)
    return watch


def _planner(
    cfg: Config,
    model: GaussianEnsemble,
    envs: RealEnvs,
    offset: int,
    sac: SACModules | None = None,
) -> PlannerPolicy:
    """A planner on ``model`` with its own generator (``run.seed + offset``)."""
    low, high = envs.bounds
    gen = torch.Generator().manual_seed(cfg.run.seed + offset)  # CPU: see fastslow.devices
    return make_planner(cfg, model, low, high, sac=sac, generator=gen)


def build_agent(cfg: Config, envs: RealEnvs, timer: Stopwatch | None = None) -> AgentBase:
    """The agent of ``agent.kind``, built from the recipe's sections on ``envs``.

    Args:
        cfg: The resolved config.
        envs: The run's real envs (a fast–slow agent's detector, then the watching
            detectors of ``switching.watch``, are appended to the training env here).
        timer: Where the agent times its steps.

    Returns:
        The agent.
    """
    agent = _build_agent(cfg, envs, timer)
    envs.watch = make_watch(cfg, envs)
    return agent


def _build_agent(cfg: Config, envs: RealEnvs, timer: Stopwatch | None) -> AgentBase:
    kind = cfg.agent.kind
    shift_steps = [s.at_step for s in cfg.env.shifts]
    if kind == "random":
        return RandomAgent(envs.env.action_spec, timer)
    if kind == "planner":
        obs_dim = envs.env.observation_spec[keys.OBSERVATION].shape[-1]
        model = construct(cfg, GaussianEnsemble, obs_dim, envs.bounds[0].numel())
        model = model.to(torch.device(cfg.run.device))
        trainer = construct(cfg, EnsembleTrainer, model, split_seed=cfg.run.seed)
        return construct(
            cfg,
            PlannerAgent,
            model,
            trainer,
            _planner(cfg, model, envs, 1),
            _planner(cfg, model, envs, 2),
            make_real_buffer(cfg.agent.buffer_size, device=model.in_mean.device),
            weights=construct(cfg, SampleWeighting),
            shift_steps=shift_steps,
            seed=cfg.run.seed,
            timer=timer,
        )
    if kind == "sac":
        learner = make_learner(cfg, envs, model_based=cfg.sac.model_based)
        return construct(cfg, SACAgent, learner, shift_steps=shift_steps, timer=timer)
    if kind == "fast_slow":
        detector = make_detector(cfg)
        envs.env.append_transform(detector)
        learner = make_learner(cfg, envs, model_based=True)
        return construct(
            cfg,
            FastSlowAgent,
            learner,
            _planner(cfg, learner.model, envs, 1, learner.sac),
            _planner(cfg, learner.model, envs, 2, learner.sac),
            detector,
            switch_back=construct(cfg, SwitchBack),
            timer=timer,
        )
    if kind == "model_error":
        learner = make_learner(cfg, envs, model_based=True)
        return construct(cfg, ModelErrorProbe, learner, envs.env.action_spec, timer=timer)
    raise ValueError(f"build_agent: unknown agent.kind {kind!r}")
