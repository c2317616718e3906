"""Collection benchmark: real-env steps/s of our pipeline in fast mode vs raw gymnasium.

Ours is what the fast-slow agent runs while it thinks fast: ``make_env`` (TorchRL
``GymEnv`` + step counter, float conversion, return sum, init tracker, dynamics shift)
plus the oracle change detector, a TorchRL ``Collector`` driving ``FastSlowPolicy`` in
fast mode (the SAC actor, 256x256), every batch added to ``D_real`` and one metrics line
per episode through :class:`~fastslow.experiments.loop.EpisodeLog`. The baseline is the
loop a user would write by hand: ``gymnasium.make("HalfCheetah-v5")``, the same actor
network called on a tensor, a tanh-Gaussian sample, ``env.step``, a reset every 250
steps. Both act with the same weights.
"""

from __future__ import annotations

import dataclasses
import tempfile
import time

import gymnasium as gym
import torch

from fastslow.bench.common import Result
from fastslow.config import Config, EnvConfig
from fastslow.sac import FastActor

__all__ = ["run"]


def _ours(cfg: Config, steps: int) -> tuple[float, FastActor]:
    from fastslow.experiments import MetricsLogger, Progress, RunContext, RunDir
    from fastslow.experiments.build import make_learner, make_planner
    from fastslow.experiments.checkpointer import Checkpointer
    from fastslow.experiments.loop import EpisodeLog, RealEnvs
    from fastslow.switching import FastSlowPolicy, OracleDetector

    envs = RealEnvs.make(cfg)
    envs.env.append_transform(OracleDetector())
    low, high = envs.bounds
    learner = make_learner(cfg, envs, model_based=True)
    slow = make_planner(cfg, learner.model, low, high, sac=learner.sac)
    policy = FastSlowPolicy(learner.sac.fast_actor, slow, mode="fast")
    run_dir = RunDir.create(cfg, root=tempfile.mkdtemp(prefix="fastslow-bench-"), name="collect")
    logger = MetricsLogger(run_dir)
    bar = Progress(steps, enabled=False)
    # The loop's log never reaches its end (no final evaluation: evaluation is not
    # collection); the collector stops after `steps`.
    endless = dataclasses.replace(cfg, agent=dataclasses.replace(cfg.agent, total_steps=2**62))
    ctx = RunContext(
        endless,
        run_dir,
        logger,
        bar,
        Checkpointer(run_dir, cfg.checkpoint, total_steps=steps, logger=logger, progress=bar),
    )
    log = EpisodeLog(ctx, envs)
    log.next_eval = 2**62
    collector = envs.collector(cfg, log.timed_policy(policy), None)
    step = 0
    start = time.perf_counter()
    for batch in collector:
        learner.add_real(batch, step)
        step += batch.numel()
        metrics = {**log.start(batch), "agent/mode": policy.mode}
        log.finish(step, batch.numel(), metrics, eval_policy=None)
    elapsed = time.perf_counter() - start
    collector.shutdown()
    logger.close()
    return step / elapsed, learner.sac.fast_actor


def _raw(actor: FastActor, steps: int, episode: int) -> float:
    net = actor.net  # the actor's MLP + NormalParamExtractor, the same weights
    env = gym.make("HalfCheetah-v5")
    obs, _ = env.reset(seed=0)
    start = time.perf_counter()
    with torch.no_grad():
        for t in range(steps):
            loc, scale = net(torch.as_tensor(obs, dtype=torch.float32))
            action = torch.tanh(loc + scale * torch.randn_like(loc))
            obs, _, terminated, truncated, _ = env.step(action.numpy())
            if terminated or truncated or (t + 1) % episode == 0:
                obs, _ = env.reset()
    elapsed = time.perf_counter() - start
    env.close()
    return steps / elapsed


def _torchrl_floor(steps: int) -> float:
    """TorchRL's ``GymEnv.rollout`` alone, random actions, no transforms: the floor."""
    from torchrl.envs import GymEnv

    env = GymEnv("HalfCheetah-v5")
    env.set_seed(0)
    env.rollout(50, break_when_any_done=False)
    start = time.perf_counter()
    env.rollout(steps, break_when_any_done=False)
    elapsed = time.perf_counter() - start
    env.close()
    return steps / elapsed


def run(*, quick: bool = False) -> list[Result]:
    """``collect/fast_mode``: our fast-mode pipeline vs a raw gymnasium loop.

    Args:
        quick: 1,000 steps per side instead of 5,000.
    """
    steps = 1_000 if quick else 5_000
    cfg = Config(env=EnvConfig(name="HalfCheetah-v5", max_episode_steps=250))
    cfg = dataclasses.replace(
        cfg,
        agent=dataclasses.replace(cfg.agent, total_steps=steps, buffer_size=steps),
        logging=dataclasses.replace(cfg.logging, progress=False),
    )
    ours, actor = _ours(cfg, steps)
    raw = _raw(actor, steps, cfg.env.max_episode_steps)
    floor = _torchrl_floor(steps)
    return [
        Result(
            name="collect/fast_mode",
            unit="steps/s",
            ours=ours,
            baseline=raw,
            baseline_name="raw gymnasium loop, same actor network",
            ratio=ours / raw,
            note=f"HalfCheetah-v5, {steps} steps each, SAC actor 256x256, one env; TorchRL "
            f"GymEnv.rollout alone (random actions, no transforms, no collector): "
            f"{floor:.0f} steps/s = {floor / raw:.2f} of raw",
        )
    ]
