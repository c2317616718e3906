"""The generic runner: one collector loop that drives every agent.

:func:`run_agent` owns what is plumbing to an agent: the real envs and their evaluation
twin (:class:`RealEnvs`), the TorchRL collector, the evaluation schedule, timings,
metrics lines, the progress bar and checkpoints (:class:`EpisodeLog`, the
:class:`~fastslow.experiments.checkpointer.Checkpointer`). It sees an agent only through
the :class:`~fastslow.agents.base.Agent` protocol, so every ``agent.kind`` runs the same
loop::

    for batch in collector:                 # one episode, acted by agent.policy
        metrics = agent.observe(batch)      # the agent learns from it
        evaluate agent.evaluation() if due; write the metrics line
        agent.end_batch(evaluation)         # e.g. the fast-slow switch back
        checkpoint if due
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.collectors import Collector
from torchrl.envs import SerialEnv, TransformedEnv

from fastslow import keys
from fastslow.agents import AgentBase, ModelErrorProbe, evaluate, evaluate_batch
from fastslow.agents.base import Policy
from fastslow.config import Config
from fastslow.devices import on_device
from fastslow.envs import DynamicsShift, make_env
from fastslow.experiments.context import RunContext
from fastslow.experiments.restored_detectors import (
    Continuation,
    continue_detectors,
    mbcd_continue_context,
    report_continuation,
    warm_start_detectors,
)
from fastslow.seeding import EVAL_SEED_OFFSET
from fastslow.switching.watch import DetectorWatch
from fastslow.timing import Stopwatch

__all__ = ["EpisodeLog", "RealEnvs", "run_agent"]


@dataclass
class RealEnvs:
    """The training env, an evaluation env that mirrors its physics, and their shifts."""

    env: TransformedEnv
    eval_env: TransformedEnv
    shift: DynamicsShift
    eval_shift: DynamicsShift
    #: Evaluation envs run as one batch (``agent.planner_eval_batch``), seeded
    #: ``seed + EVAL_SEED_OFFSET + 1000 (i + 1)`` (apart from every run's eval env for
    #: seeds below 1000); built by :meth:`batch_eval_env`.
    batch_envs: list[TransformedEnv] = field(default_factory=list)
    _batch_env: SerialEnv | None = None
    #: Detectors that only watch the training env (``switching.watch``), or None.
    watch: DetectorWatch | None = None
    #: The recipe the envs were made from (:meth:`make`).
    cfg: Config | None = None
    #: Which detectors :meth:`start_at` continued from the earlier run (None: not started
    #: from one).
    continuation: Continuation | None = None

    @classmethod
    def make(cls, cfg: Config) -> RealEnvs:
        """Both envs of a recipe (and, for batched planner evaluation, its eval batch)."""
        env = make_env(cfg.env, seed=cfg.run.seed)
        eval_env = make_env(cfg.env, seed=cfg.run.seed + EVAL_SEED_OFFSET, schedule=False)
        envs = cls(env, eval_env, env.transform[-1], eval_env.transform[-1], cfg=cfg)
        n = min(cfg.agent.planner_eval_batch, cfg.agent.eval_episodes)
        if n > 1 and cfg.agent.kind in ("planner", "fast_slow"):
            envs.batch_envs = [
                make_env(
                    cfg.env, seed=cfg.run.seed + EVAL_SEED_OFFSET + 1000 * (i + 1), schedule=False
                )
                for i in range(n)
            ]
        return envs

    def batch_eval_env(self) -> SerialEnv:
        """The batched evaluation env (a TorchRL ``SerialEnv`` over :attr:`batch_envs`).

        The sub-envs are ours (built in :meth:`make`), so their physics can mirror the
        training env's and their reset RNGs be checkpointed. TorchRL's spec probe calls
        each factory once and closes what it returns; for gymnasium's MuJoCo envs that
        only frees the (unused) renderer, and the same objects then step.
        """
        if self._batch_env is None:
            self._batch_env = SerialEnv(
                len(self.batch_envs), [(lambda e=e: e) for e in self.batch_envs]
            )
        return self._batch_env

    def collector(self, cfg: Config, policy: Policy, random_steps: int | None) -> Collector:
        """A TorchRL collector on the training env: one episode per batch.

        Built with ``track_traj_ids=False``: nothing here reads the collector's
        ``("collector", "traj_ids")`` (``D_real`` keeps the transition keys only, and a
        checkpoint keeps the collector's frame count), and tracking them costs a copy
        and an update of that entry on every step, carried through every batch
        (``benchmarks/collect_ladder.py``). The batches are otherwise the same.

        Args:
            cfg: The resolved config.
            policy: The acting policy.
            random_steps: Act at random for the first this many steps (``None``: never).
        """
        return Collector(
            self.env,
            policy,
            frames_per_batch=min(cfg.env.max_episode_steps, cfg.agent.total_steps),
            total_frames=cfg.agent.total_steps,
            init_random_frames=random_steps,
            track_traj_ids=False,
        )

    def start_at(
        self, step: int, source: dict[str, Any] | None = None, source_cfg: Config | None = None
    ) -> None:
        """Continue another run's step count (``run.init_from``; before the collector).

        The shift schedule jumps to ``step``; an oracle detector is primed with the
        values in force before it, so that a change scheduled at ``step`` is flagged;
        detectors that watched the earlier run (its checkpoint's ``envs`` part
        ``source``, config ``source_cfg``) are continued where they fit
        (:mod:`fastslow.experiments.restored_detectors`; the outcome in
        :attr:`continuation`); an MBCD detector not continued continues the context
        the earlier run's ``step`` steps began.
        """
        from fastslow.switching import OracleDetector

        self.shift.set_global_step(step)
        before = self.shift.scheduled_values(step - 1) if step > 0 else self.shift.nominal
        for t in self.env.transform:
            if isinstance(t, OracleDetector):
                t.prime(before)
        done = Continuation()
        cfg = self.cfg
        if source and source_cfg and cfg and cfg.switching.continue_detectors:
            done = continue_detectors(self.env, source, source_cfg, cfg)
        mbcd_continue_context(self.env, step, set(done.continued))
        self.continuation = done

    def state_dict(self) -> dict[str, Any]:
        """Both envs' transform state and reset RNGs (for checkpoints).

        The training env's reset RNG is kept as it was just before its last reset, so
        that a collector built on the restored env starts that same episode again.
        """
        gym_eval = self.eval_shift.simulator
        return {
            "env": self.env.transform.state_dict(),
            # the watching detectors again, by name and kind: a run started from this
            # checkpoint (run.init_from) continues them (continue_detectors); a resume
            # restores them through "env"
            "watch": {
                name: {"kind": type(det).__name__, "state": det.state_dict()}
                for name, det in (self.watch.detectors.items() if self.watch else ())
            },
            "eval_env": self.eval_env.transform.state_dict(),
            "eval_rng": copy.deepcopy(gym_eval.np_random.bit_generator.state),
            "batch_eval_rngs": [
                copy.deepcopy(e.transform[-1].simulator.np_random.bit_generator.state)
                for e in self.batch_envs
            ],
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` (before a collector is built on the env)."""
        self.env.transform.load_state_dict(state["env"])
        self.eval_env.transform.load_state_dict(state["eval_env"])
        self.shift.rewind_reset_rng()
        self.eval_shift.simulator.np_random.bit_generator.state = copy.deepcopy(state["eval_rng"])
        for e, rng in zip(self.batch_envs, state.get("batch_eval_rngs", []), strict=False):
            e.transform[-1].simulator.np_random.bit_generator.state = copy.deepcopy(rng)

    @property
    def bounds(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Action bounds ``(low, high)``."""
        space = self.env.action_spec.space
        return space.low.float(), space.high.float()

    def evaluate(
        self,
        ctx: RunContext,
        policy: Policy,
        step: int,
        extra: dict[str, Any] | None = None,
        *,
        batched: bool = False,
    ) -> dict[str, Any]:
        """Evaluate under the training env's current physics and log ``eval/…``.

        Args:
            ctx: The run's context.
            policy: The policy to evaluate.
            step: The real step to log at.
            extra: More metrics for the line.
            batched: Run the episodes on the batched eval env (planner policies, when
                ``agent.planner_eval_batch > 1``): one planning call per step for all.
        """
        self.eval_shift.set_values(self.shift.values)
        policy = on_device(policy, ctx.device)  # the envs are on the CPU
        kw = {"episodes": ctx.cfg.agent.eval_episodes, "max_steps": ctx.cfg.env.max_episode_steps}
        if batched and self.batch_envs:
            for e in self.batch_envs:
                e.transform[-1].set_values(self.shift.values)
            out = evaluate_batch(self.batch_eval_env(), policy, **kw)
        else:
            out = evaluate(self.eval_env, policy, **kw)
        metrics: dict[str, Any] = {f"eval/{k}": v for k, v in out.items()}
        metrics.update(extra or {})
        metrics.update({f"eval/{k}": v for k, v in self.eval_shift.values.items()})
        ctx.logger.log(step, metrics)
        return metrics


class _TimedPolicy(TensorDictModuleBase):
    """A policy whose forward time goes to its :class:`EpisodeLog` (``time/act_s``)."""

    def __init__(self, policy: TensorDictModuleBase, log: EpisodeLog) -> None:
        super().__init__()
        self.policy, self._log = policy, log
        self.in_keys, self.out_keys = list(policy.in_keys), list(policy.out_keys)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        start = time.perf_counter()
        out = self.policy(tensordict)
        self._log.timing["time/act_s"] += time.perf_counter() - start
        return out


class EpisodeLog:
    """Per-batch bookkeeping of the runner: metrics, timings, evaluations, progress.

    The runner calls :meth:`start` with each collector batch and ends it with
    :meth:`finish`, which evaluates when due and writes one metrics line. Timings are
    cumulative seconds under ``time/…`` on a :class:`~fastslow.timing.Stopwatch` shared
    with the agent: the profile of where a run's hours go.
    """

    def __init__(self, ctx: RunContext, envs: RealEnvs, watch: Stopwatch | None = None) -> None:
        self.ctx, self.envs = ctx, envs
        self.watch = watch if watch is not None else Stopwatch()
        for name in ("collect", "act", "eval", "log"):
            self.watch.timing.setdefault(f"time/{name}_s", 0.0)
        self.next_eval = 0
        self.last_eval: dict[str, Any] = {}
        self._tick = time.perf_counter()

    @property
    def timing(self) -> dict[str, float]:
        """Cumulative seconds by ``time/<name>_s`` (the shared stopwatch's)."""
        return self.watch.timing

    def state_dict(self) -> dict[str, Any]:
        """Timings and the evaluation schedule (for checkpoints)."""
        return {
            "timing": dict(self.timing),
            "next_eval": self.next_eval,
            "last_eval": dict(self.last_eval),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`."""
        self.watch.timing.clear()
        self.watch.timing.update(state["timing"])
        self.next_eval = state["next_eval"]
        self.last_eval = dict(state["last_eval"])
        self._tick = time.perf_counter()

    def timed_policy(self, policy: Policy) -> Policy:
        """``policy`` for the collector, its forward time added to ``time/act_s``.

        ``time/collect_s`` holds acting and env stepping together; this separates the
        acting (the SAC actor, or planning) from the simulator.
        """
        if not isinstance(policy, TensorDictModuleBase):  # e.g. TorchRL's RandomPolicy
            return policy
        return _TimedPolicy(policy, self)

    def start(self, batch: TensorDictBase) -> dict[str, Any]:
        """Book the collection time and the batch's training-episode returns."""
        self.timing["time/collect_s"] += time.perf_counter() - self._tick
        metrics: dict[str, Any] = {}
        done = batch[keys.NEXT, keys.DONE].squeeze(-1)
        if done.any():
            metrics["train/episode_return"] = float(
                batch[keys.NEXT, keys.EPISODE_RETURN][done].mean()
            )
        return metrics

    def finish(
        self,
        step: int,
        steps: int,
        metrics: dict[str, Any],
        *,
        eval_policy: Policy | None,
        eval_extra: dict[str, Any] | None = None,
        eval_batched: bool = False,
    ) -> dict[str, Any] | None:
        """Evaluate if due, write the metrics line, advance the progress bar.

        Returns:
            The evaluation's metrics if one ran, else ``None``.
        """
        cfg = self.ctx.cfg
        metrics.update({f"env/{k}": v for k, v in self.envs.shift.values.items()})
        ran = None
        if step >= self.next_eval or step >= cfg.agent.total_steps:
            if eval_policy is None:
                raise ValueError(f"an evaluation is due at step {step} and eval_policy is None")
            with self.watch.timed("eval"):
                ran = self.envs.evaluate(
                    self.ctx, eval_policy, step, extra=eval_extra, batched=eval_batched
                )
            self.last_eval = ran
            while self.next_eval <= step:
                self.next_eval += cfg.agent.eval_every
        with self.watch.timed("log"):
            self.ctx.logger.log(step, {**metrics, **self.timing})
            self.ctx.progress.advance(
                steps,
                eval=self.last_eval.get("eval/return_mean"),
                mode=metrics["agent/mode"],
                g=self.envs.shift.values.get("gravity"),
            )
        self._tick = time.perf_counter()
        return ran


def run_agent(ctx: RunContext, envs: RealEnvs, agent: AgentBase) -> dict[str, Any]:
    """Drive ``agent`` for ``agent.total_steps`` real steps (or a probe's episodes).

    Args:
        ctx: The run's config, directory, logger, progress bar and checkpointer.
        envs: The real envs the agent was built on.
        agent: The agent (its timer is the runner's stopwatch, see
            :func:`fastslow.experiments.build.build_agent`).

    Returns:
        Summary metrics of the run: the last evaluation (a probe's report).
    """
    if isinstance(agent, ModelErrorProbe):
        return _run_probe(ctx, envs, agent)
    cfg = ctx.cfg
    log = EpisodeLog(ctx, envs, agent.timer)
    parts = {"envs": envs, "log": log, **agent.parts()}
    if agent.evaluate_first and not ctx.checkpoints.resuming and ctx.checkpoints.init is None:
        log.last_eval = envs.evaluate(ctx, agent.evaluation().policy, 0)
        log.next_eval = cfg.agent.eval_every
    policy = log.timed_policy(on_device(agent.policy, ctx.device))
    init = ctx.checkpoints.init  # the run.init_from source; None once resuming (or started)
    collector = ctx.checkpoints.start(
        parts, lambda: envs.collector(cfg, policy, agent.random_steps)
    )
    agent.begin()
    watch = envs.watch
    if watch is not None:
        watch.arm(agent.fitted_model())
    if init is not None:
        done = envs.continuation or Continuation()
        report_continuation(ctx, done)
        if cfg.switching.warm_start:
            warm_start_detectors(ctx, envs.env, agent, skip=set(done.continued))
    try:
        for batch in collector:
            metrics = log.start(batch)
            first = agent.step
            metrics.update(agent.observe(batch))
            if watch is not None:  # scored during collection; the refitted model next
                metrics.update(watch.observe(batch, first))
                watch.arm(agent.fitted_model())
            step = agent.step
            ev = agent.evaluation()
            evaluated = log.finish(
                step,
                batch.numel(),
                metrics,
                eval_policy=ev.policy,
                eval_extra=ev.extra or None,
                eval_batched=ev.batched,
            )
            if extra := agent.end_batch(evaluated):
                ctx.logger.log(step, extra)
            for note in agent.notes:
                ctx.progress.write(note)
            agent.notes.clear()
            ctx.checkpoints.after_batch(step, batch, parts, collector)
    finally:
        collector.shutdown()
    return log.last_eval


def _run_probe(ctx: RunContext, envs: RealEnvs, agent: ModelErrorProbe) -> dict[str, Any]:
    """A probe: restore (``run.init_from``), collect its episodes, report; nothing trains."""
    cfg = ctx.cfg
    ctx.checkpoints.start({"envs": envs, **agent.parts()}, lambda: None)
    agent.begin()
    steps = cfg.env.max_episode_steps
    collector = Collector(
        envs.env,
        on_device(agent.policy, ctx.device),
        frames_per_batch=steps,
        total_frames=agent.probe_episodes * steps,
        track_traj_ids=False,  # as RealEnvs.collector: nothing reads them
    )
    try:
        for batch in collector:
            agent.observe(batch)
    finally:
        collector.shutdown()
    summary = agent.finish(ctx.run_dir.path, steps, envs.shift.values)
    ctx.logger.log(agent.step, summary)
    ctx.progress.advance(cfg.agent.total_steps - ctx.progress.n)
    return summary
