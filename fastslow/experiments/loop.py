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
from fastslow.config import Config
from fastslow.devices import on_device
from fastslow.envs import DynamicsShift, make_env
from fastslow.experiments.context import RunContext
from fastslow.seeding import EVAL_SEED_OFFSET
from fastslow.switching.detectors import DetectorTransform
from fastslow.switching.warm import warm_start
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

    @classmethod
    def make(cls, cfg: Config) -> RealEnvs:
        """Both envs of a recipe (and, for batched planner evaluation, its eval batch)."""
        env = make_env(cfg.env, seed=cfg.run.seed)
        eval_env = make_env(cfg.env, seed=cfg.run.seed + EVAL_SEED_OFFSET, schedule=False)
        envs = cls(env, eval_env, env.transform[-1], eval_env.transform[-1])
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

    def collector(self, cfg: Config, policy: Any, random_steps: int | None) -> Collector:
        """A TorchRL collector on the training env: one episode per batch.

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
        )

    def start_at(self, step: int) -> None:
        """Continue another run's step count (``run.init_from``; before the collector).

        The shift schedule jumps to ``step``; an oracle detector is primed with the
        values in force before it, so that a change scheduled at ``step`` is flagged; an
        MBCD detector continues the context the earlier run's ``step`` steps began.
        """
        from fastslow.switching import MBCDDetector, OracleDetector

        self.shift.set_global_step(step)
        before = self.shift.scheduled_values(step - 1) if step > 0 else self.shift.nominal
        for t in self.env.transform:
            if isinstance(t, OracleDetector):
                t.prime(before)
            elif isinstance(t, MBCDDetector):
                t.continue_context(step)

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
        policy: Any,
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

    def timed_policy(self, policy: Any) -> Any:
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
        eval_policy: Any,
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
        continued: dict[str, str] = {}
        if cfg.switching.continue_detectors:
            source = init.payload["parts"].get("envs", {})
            continued = continue_detectors(ctx, envs, source, init.cfg)
        if cfg.switching.warm_start:
            warm_start_detectors(ctx, envs, agent, skip=set(continued))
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


def _detectors(envs: RealEnvs) -> list[tuple[str, DetectorTransform]]:
    """The training env's detectors: ``("detector", the agent's own)``, ``(watch name, …)``."""
    out = []
    for t in envs.env.transform:
        if isinstance(t, DetectorTransform):
            key = t.out_keys[0]
            name = key[1] if isinstance(key, tuple) and key[0] == keys.WATCH else "detector"
            out.append((name, t))
    return out


def _settings(det: DetectorTransform) -> dict[str, Any]:
    """A detector's scalar settings (what its recipe keys set)."""
    return {
        k: v
        for k, v in vars(det).items()
        if not k.startswith("_") and k != "training" and isinstance(v, bool | int | float | str)
    }


def continue_detectors(
    ctx: RunContext, envs: RealEnvs, source: dict[str, Any], source_cfg: Config
) -> dict[str, str]:
    """Continue the detectors that watched the run a restored run starts from.

    A pretraining run with ``switching.watch`` checkpoints each watching detector by
    name and kind (:meth:`RealEnvs.state_dict`); a run started from it continues them —
    its watcher of the same name and kind, and its own detector from the pretraining's
    watcher of the same kind — exactly where they stood: calibrated, as a deployed
    agent's detector would be, on episodes scored live (each before the refit on it),
    not on a replay (:func:`warm_start_detectors`, which the others still get). Only
    where the detector's settings are the pretraining's (a state calibrated under other
    settings would not mean the same). The map goes to ``run.json``
    (``detectors_continued``) and the progress bar.

    Returns:
        ``{detector: the pretraining's watcher it continues}`` (``detector`` for the
        agent's own, else the watch name).
    """
    from fastslow.experiments.build import make_detector  # build imports this module

    saved: dict[str, dict[str, Any]] = source.get("watch") or {}
    continued: dict[str, str] = {}
    for name, det in _detectors(envs):
        kind = type(det).__name__
        same = [n for n, s in saved.items() if s["kind"] == kind]
        origin = name if name in same else (same[0] if name == "detector" and same else None)
        if origin is not None and _settings(det) == _settings(make_detector(source_cfg, origin)):
            det.load_state_dict(saved[origin]["state"])
            continued[name] = origin
    if continued:
        ctx.run_dir.update_status(detectors_continued=continued)
        ctx.progress.write(
            "detectors continued from the restored run's watchers: "
            + ", ".join(k if k == v else f"{k} (from {v})" for k, v in continued.items())
        )
    return continued


def warm_start_detectors(
    ctx: RunContext, envs: RealEnvs, agent: AgentBase, skip: frozenset[str] | set[str] = frozenset()
) -> dict[str, int]:
    """Calibrate a restored run's detectors on its ``D_real``'s held-out past.

    Every armed detector on the training env (the agent's own and the watching ones)
    but those in ``skip`` (continued, :func:`continue_detectors`) replays the held-out
    transitions of the restored ``D_real``'s last episodes
    (:mod:`fastslow.switching.warm`); the counts go to ``run.json`` (``warm_start``)
    and the progress bar, with ``warm_start_notes`` for a detector left uncalibrated
    or that alarmed while replaying.

    Returns:
        Transitions replayed, by detector (``detector`` for the agent's own, else the
        watch name); empty where there is nothing to replay.
    """
    rows = agent.held_out_real()
    if rows is None:
        return {}
    counts: dict[str, int] = {}
    notes: dict[str, dict[str, Any]] = {}
    for name, t in _detectors(envs):
        if name not in skip:
            warm = warm_start(t, rows, ctx.cfg.env.max_episode_steps)
            if warm.transitions:
                counts[name] = warm.transitions
                if not warm.calibrated or warm.alarms:
                    notes[name] = {"calibrated": warm.calibrated, "alarms": warm.alarms}
    if counts:
        extra = {"warm_start_notes": notes} if notes else {}
        ctx.run_dir.update_status(warm_start=counts, **extra)
        ctx.progress.write(
            "detectors calibrated on the restored D_real's held-out past: "
            + ", ".join(f"{k} {v} transitions" for k, v in counts.items())
            + "".join(
                f"; {k}: {'' if v['calibrated'] else 'NOT calibrated, '}{v['alarms']} alarm(s)"
                for k, v in notes.items()
            )
        )
    return counts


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
