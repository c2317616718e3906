"""The ``env`` and ``agent`` sections: the real env, its shifts, the agent and its budget."""

from __future__ import annotations

import difflib
import itertools
from dataclasses import dataclass
from typing import Literal

from fastslow.config.fields import _f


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
