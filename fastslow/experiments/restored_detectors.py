"""How a restored run's change detectors start: continued, or warm-started.

A run from another run's checkpoint (``run.init_from``, the Figs. 6-7 protocol) starts
*at* the change. A detector that calibrated on that run's own first episodes would
calibrate on the changed world and could never flag the change. Two ways out:

* **continued** (``switching.continue_detectors``): the pretraining ran with
  ``switching.watch``, so its checkpoint holds each watching detector's state by name
  and kind (:meth:`~fastslow.experiments.loop.RealEnvs.state_dict`). The restored run's
  watcher of the same name, and its own detector from the pretraining's watcher of the
  same kind, go on exactly where those stood — calibrated on episodes scored live, each
  before the refit on it, as a deployed agent's detector would be. Only where the
  detector's settings and the episode length are the pretraining's, and only a
  calibrated state (otherwise it would finish calibrating on the changed world);
  :func:`continue_detectors` runs before the collector's first reset, so no partial
  episode carries over.
* **warm-started** (``switching.warm_start``, :mod:`fastslow.switching.warm`): every
  other learned detector replays the held-out rows of the restored ``D_real``'s last
  episodes, scored by the restored model (:func:`warm_start_detectors`).

``run.json`` records which: ``detectors_continued`` (detector -> the pretraining's
watcher), ``detectors_not_continued`` (detector -> why), ``warm_start`` (detector ->
transitions replayed) and ``warm_start_notes``.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from torchrl.envs import TransformedEnv

from fastslow import keys
from fastslow.config import Config
from fastslow.switching import EvidenceRecorder, MBCDDetector, OracleDetector
from fastslow.switching.detectors import DetectorTransform
from fastslow.switching.warm import warm_start

if TYPE_CHECKING:
    from fastslow.agents import AgentBase
    from fastslow.experiments.context import RunContext

__all__ = [
    "Continuation",
    "continue_detectors",
    "detectors",
    "mbcd_continue_context",
    "report_continuation",
    "warm_start_detectors",
]


def detectors(env: TransformedEnv) -> list[tuple[str, DetectorTransform]]:
    """``env``'s detectors by name: ``detector`` (the agent's own), else the watch name."""
    out = []
    for t in env.transform:
        if isinstance(t, DetectorTransform):
            key = t.out_keys[0]
            name = key[1] if isinstance(key, tuple) and key[0] == keys.WATCH else "detector"
            out.append((name, t))
    return out


def _settings(det: DetectorTransform) -> dict[str, Any]:
    """A detector's scalar settings (what its recipe keys set; its state is elsewhere)."""
    return {
        k: v
        for k, v in vars(det).items()
        if not k.startswith("_") and k != "training" and isinstance(v, bool | int | float | str)
    }


@dataclass
class Continuation:
    """What :func:`continue_detectors` did.

    Examples:
        >>> done = Continuation({"learned": "learned"}, {"bias": "margin 1.5 there, 2.0 here"})
        >>> sorted(done.continued), done.not_continued["bias"]
        (['learned'], 'margin 1.5 there, 2.0 here')
    """

    #: detector -> the pretraining's watcher it continues
    continued: dict[str, str] = field(default_factory=dict)
    #: detector -> why it was not continued although the pretraining had its kind
    not_continued: dict[str, str] = field(default_factory=dict)


def continue_detectors(
    env: TransformedEnv, source: dict[str, Any], source_cfg: Config, cfg: Config
) -> Continuation:
    """Load the pretraining's watcher states into ``env``'s detectors where they fit.

    Args:
        env: The restored run's training env (before its collector is built).
        source: The pretraining checkpoint's ``envs`` part.
        source_cfg: The pretraining run's config.
        cfg: The restored run's config.

    Returns:
        Which detectors were continued, and which not and why.

    Examples:
        >>> from fastslow.config import load_config
        >>> from fastslow.envs import make_env
        >>> cfg = load_config("recipes/quickstart_scratch.yaml")
        >>> continue_detectors(make_env(cfg.env), {}, cfg, cfg)
        Continuation(continued={}, not_continued={})
    """
    from fastslow.experiments.build import make_detector  # build imports the loop

    saved: dict[str, dict[str, Any]] = source.get("watch") or {}
    out = Continuation()
    for name, det in detectors(env):
        if isinstance(det, OracleDetector | EvidenceRecorder):
            continue  # nothing calibrated to carry over
        same = [n for n, s in saved.items() if s["kind"] == type(det).__name__]
        origin = name if name in same else (same[0] if name == "detector" and same else None)
        if origin is None:
            continue
        theirs, ours = _settings(make_detector(source_cfg, origin)), _settings(det)
        if source_cfg.env.max_episode_steps != cfg.env.max_episode_steps:
            out.not_continued[name] = (
                f"env.max_episode_steps {source_cfg.env.max_episode_steps} there, "
                f"{cfg.env.max_episode_steps} here"
            )
            continue
        if theirs != ours:
            diff = [k for k in ours if theirs.get(k) != ours[k]]
            out.not_continued[name] = ", ".join(
                f"{k} {theirs.get(k)} there, {ours[k]} here" for k in diff
            )
            continue
        before = copy.deepcopy(det.state_dict())
        det.load_state_dict(saved[origin]["state"])
        if not getattr(det, "calibrated", True):
            det.load_state_dict(before)
            out.not_continued[name] = "still calibrating at the pretraining's checkpoint"
            continue
        out.continued[name] = origin
    return out


def report_continuation(ctx: RunContext, done: Continuation) -> None:
    """Write a :class:`Continuation` to ``run.json`` and the progress bar."""
    status: dict[str, Any] = {}
    if done.continued:
        status["detectors_continued"] = done.continued
        ctx.progress.write(
            "detectors continued from the restored run's watchers: "
            + ", ".join(k if k == v else f"{k} (from {v})" for k, v in done.continued.items())
        )
    if done.not_continued:
        status["detectors_not_continued"] = done.not_continued
        ctx.progress.write(
            "not continued: " + "; ".join(f"{k}: {v}" for k, v in done.not_continued.items())
        )
    if status:
        ctx.run_dir.update_status(**status)


def warm_start_detectors(
    ctx: RunContext,
    env: TransformedEnv,
    agent: AgentBase,
    skip: frozenset[str] | set[str] = frozenset(),
) -> dict[str, int]:
    """Calibrate a restored run's detectors on its ``D_real``'s held-out past.

    Every armed detector on the training env (the agent's own and the watching ones)
    but those in ``skip`` (continued) replays the held-out transitions of the restored
    ``D_real``'s last episodes (:mod:`fastslow.switching.warm`); the counts go to
    ``run.json`` (``warm_start``) and the progress bar, with ``warm_start_notes`` for a
    detector left uncalibrated or that alarmed while replaying.

    Returns:
        Transitions replayed, by detector (``detector`` for the agent's own, else the
        watch name); empty where there is nothing to replay.
    """
    rows = agent.held_out_real()
    if rows is None:
        return {}
    counts: dict[str, int] = {}
    notes: dict[str, dict[str, Any]] = {}
    for name, t in detectors(env):
        if name in skip:
            continue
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


def mbcd_continue_context(env: TransformedEnv, step: int, skip: set[str]) -> None:
    """MBCD detectors not continued: count the earlier run's ``step`` steps in their context."""
    for name, t in detectors(env):
        if isinstance(t, MBCDDetector) and name not in skip:
            t.continue_context(step)
