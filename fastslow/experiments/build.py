"""Recipe -> agent: the one place where a config's sections become an agent's parts.

:func:`build_agent` reads the ``agent.kind`` and builds that agent from components,
each from its recipe section (:mod:`fastslow.factory` for the model, its trainer and
the planners). The agents themselves take only components and plain settings, so a
user's own pipeline can build them by hand (``docs/tutorial.md``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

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
from fastslow.config import Config, ModelConfig
from fastslow.factory import make_model, make_model_trainer, make_planner
from fastslow.models import GaussianEnsemble, SampleWeighting
from fastslow.planners import PlannerPolicy
from fastslow.sac import SACModules, SACUpdate, done_fn_for, make_sac
from fastslow.switching import EpisodeErrorDetector, MBCDDetector, OracleDetector, SwitchBack
from fastslow.timing import Stopwatch

if TYPE_CHECKING:
    from fastslow.experiments.loop import RealEnvs

__all__ = ["build_agent", "make_detector", "make_learner", "sample_weights"]


def sample_weights(cfg: ModelConfig) -> SampleWeighting:
    """``weights(collected_at, change_step)`` of a recipe's ``model.weighting``."""
    return SampleWeighting(cfg.weighting, cfg.new_sample_weight, cfg.weight_half_life)


def make_learner(cfg: Config, envs: RealEnvs, *, model_based: bool) -> MBPOLearner:
    """SAC, ``D_real`` and (model-based) the model, its trainer and ``D_art``.

    Built in this order (each draws its initial weights from the global RNG): SAC, its
    update, ``D_real``, the model, its trainer, ``D_art``.
    """
    low, high = envs.bounds
    obs_dim = envs.env.observation_spec[keys.OBSERVATION].shape[-1]
    s = cfg.sac
    sac = make_sac(
        obs_dim,
        low,
        high,
        hidden_size=s.hidden_size,
        hidden_layers=s.hidden_layers,
        gamma=s.gamma,
        tau=s.tau,
        alpha_init=s.alpha_init,
        loss=s.loss,
    )
    update = SACUpdate(
        sac,
        learning_rate=s.learning_rate,
        fused=s.fused,
        compile=s.compile,
        nan_check_every=s.nan_check_every,
    )
    d_real = make_real_buffer(cfg.agent.buffer_size)
    mbpo = None
    if model_based:
        model = make_model(cfg.model, obs_dim, low.numel())
        mbpo = MBPOModel(
            model=model,
            trainer=make_model_trainer(cfg.model, model, split_seed=cfg.run.seed),
            d_art=TensorDictReplayBuffer(storage=LazyTensorStorage(s.art_capacity)),
            done_fn=done_fn_for(cfg.env.name),
            weights=sample_weights(cfg.model),
            propagation=cfg.model.propagation,
        )
    schedule = MBPOSchedule(
        batch_size=s.batch_size,
        real_ratio=s.real_ratio,
        rollout_length=s.rollout_length,
        rollouts_initial=s.rollouts_initial,
        rollouts_per_epoch=s.rollouts_per_epoch,
    )
    return MBPOLearner(sac, update, d_real, mbpo, schedule=schedule, seed=cfg.run.seed)


def make_detector(cfg: Config) -> OracleDetector | EpisodeErrorDetector | MBCDDetector:
    """The change detector of ``switching.detector``."""
    sw = cfg.switching
    if sw.detector == "oracle":
        return OracleDetector()
    if sw.detector == "mbcd":
        m = sw.mbcd
        return MBCDDetector(
            threshold=m.threshold, num_stds=m.num_stds, max_std=m.max_std, min_steps=m.min_steps
        )
    return EpisodeErrorDetector(calibration_episodes=sw.calibration_episodes)


def _planner(
    cfg: Config,
    model: GaussianEnsemble,
    envs: RealEnvs,
    offset: int,
    sac: SACModules | None = None,
) -> PlannerPolicy:
    """A planner on ``model`` with its own generator (``run.seed + offset``).

    SAC-adjusted when ``sac`` is given and ``planner.prior`` is ``sac``.
    """
    low, high = envs.bounds
    return make_planner(
        cfg.planner,
        model,
        low,
        high,
        act=sac.act if sac is not None else None,
        sample=sac.sample if sac is not None else None,
        generator=torch.Generator().manual_seed(cfg.run.seed + offset),
    )


def build_agent(cfg: Config, envs: RealEnvs, timer: Stopwatch | None = None) -> AgentBase:
    """The agent of ``agent.kind``, built from the recipe's sections on ``envs``.

    Args:
        cfg: The resolved config.
        envs: The run's real envs (a fast–slow agent's detector is appended to the
            training env here).
        timer: Where the agent times its steps.

    Returns:
        The agent.
    """
    kind, a = cfg.agent.kind, cfg.agent
    shift_steps = [s.at_step for s in cfg.env.shifts]
    if kind == "random":
        return RandomAgent(envs.env.action_spec, timer)
    if kind == "planner":
        low = envs.bounds[0]
        obs_dim = envs.env.observation_spec[keys.OBSERVATION].shape[-1]
        model = make_model(cfg.model, obs_dim, low.numel())
        trainer = make_model_trainer(cfg.model, model, split_seed=cfg.run.seed)
        return PlannerAgent(
            model,
            trainer,
            _planner(cfg, model, envs, 1),
            _planner(cfg, model, envs, 2),
            make_real_buffer(a.buffer_size),
            weights=sample_weights(cfg.model),
            random_steps=a.random_steps,
            shift_steps=shift_steps,
            seed=cfg.run.seed,
            timer=timer,
        )
    if kind == "sac":
        return SACAgent(
            make_learner(cfg, envs, model_based=cfg.sac.model_based),
            random_steps=a.random_steps,
            updates_per_step=cfg.sac.updates_per_step,
            retrain_delay=cfg.sac.retrain_delay,
            shift_steps=shift_steps,
            timer=timer,
        )
    if kind == "fast_slow":
        sw = cfg.switching
        detector = make_detector(cfg)
        envs.env.append_transform(detector)
        learner = make_learner(cfg, envs, model_based=True)
        return FastSlowAgent(
            learner,
            _planner(cfg, learner.model, envs, 1, learner.sac),
            _planner(cfg, learner.model, envs, 2, learner.sac),
            detector,
            switch_back=SwitchBack(
                list(sw.switch_back),
                combine=sw.combine,
                planner_steps=sw.planner_steps,
                return_fraction=sw.return_fraction,
                error_tolerance=sw.error_tolerance,
            ),
            random_steps=a.random_steps,
            updates_per_step=cfg.sac.updates_per_step,
            sac_burn_in=sw.sac_burn_in,
            timer=timer,
        )
    if kind == "model_error":
        learner = make_learner(cfg, envs, model_based=True)
        return ModelErrorProbe(learner, envs.env.action_spec, episodes=a.eval_episodes, timer=timer)
    raise ValueError(f"build_agent: unknown agent.kind {kind!r}")
