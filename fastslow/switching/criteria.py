"""Switch-back criteria: when the slow system hands back to the fast one.

Each criterion sees the agent's :class:`SlowPhase` record and says whether it holds;
:func:`should_switch_back` combines them with ``any`` or ``all``.

- ``budget``: the planner has acted ``planner_steps`` real steps since the change (the
  paper's Fig. 7 protocol: 10,000);
- ``return``: the planner's latest eval return reached ``return_fraction`` of the last
  eval return before the change (paper Sec. III: "once the Planner reaches a sufficient
  reward level");
- ``model_error``: the model's one-step error on the latest episode (before it was
  refitted on it) is back within ``error_tolerance`` of its pre-change level.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

__all__ = ["SlowPhase", "SwitchBack", "should_switch_back"]


@dataclass
class SlowPhase:
    """What the agent knows about the current slow phase.

    Attributes:
        change_step: Global step at which the change was detected.
        step: Global step now.
        pre_change_return: Last eval return in fast mode before the change (``None``
            if there was no evaluation yet).
        planner_return: Latest eval return of the planner in this phase (``None``
            before the first).
        pre_change_error: The model's one-step error on real episodes before the
            change (``None`` if unknown).
        model_error: Its one-step error on the latest episode of this phase.
    """

    change_step: int
    step: int
    pre_change_return: float | None = None
    planner_return: float | None = None
    pre_change_error: float | None = None
    model_error: float | None = None

    @property
    def planner_steps(self) -> int:
        """Real steps taken since the change."""
        return self.step - self.change_step


def _return_recovered(phase: SlowPhase, fraction: float) -> bool:
    if phase.pre_change_return is None or phase.planner_return is None:
        return False
    ref = phase.pre_change_return
    # returns can be negative: "a fraction of" means within (1 - fraction) of |ref| below it
    return phase.planner_return >= ref - (1 - fraction) * abs(ref)


#: The switch-back criteria :func:`should_switch_back` knows.
_CRITERIA = ("budget", "return", "model_error")


def _check_combine(combine: str, who: str) -> None:
    if combine not in ("any", "all"):
        raise ValueError(f"{who}: combine must be 'any' or 'all', got {combine!r}")


def should_switch_back(
    phase: SlowPhase,
    criteria: Sequence[str],
    *,
    combine: str = "any",
    planner_steps: int = 10_000,
    return_fraction: float = 0.9,
    error_tolerance: float = 0.2,
) -> bool:
    """Whether the slow phase is over.

    Examples:
        >>> phase = SlowPhase(change_step=1000, step=3500, pre_change_return=100.0,
        ...                   planner_return=95.0)
        >>> should_switch_back(phase, ["budget"], planner_steps=2500)
        True
        >>> should_switch_back(phase, ["budget", "return"], combine="all",
        ...                    planner_steps=5000)
        False
    """
    _check_combine(combine, "should_switch_back")
    checks = []
    for name in criteria:
        if name == "budget":
            checks.append(phase.planner_steps >= planner_steps)
        elif name == "return":
            checks.append(_return_recovered(phase, return_fraction))
        elif name == "model_error":
            checks.append(
                phase.pre_change_error is not None
                and phase.model_error is not None
                and phase.model_error <= (1 + error_tolerance) * phase.pre_change_error
            )
        else:
            raise ValueError(
                f"should_switch_back: unknown criterion {name!r}; expected one of {list(_CRITERIA)}"
            )
    return all(checks) if combine == "all" else any(checks)


@dataclass
class SwitchBack:
    """The switch-back rule of an agent: criteria and their settings, as one callable.

    Attributes:
        criteria: ``budget``, ``return`` and/or ``model_error``.
        combine: ``any`` or ``all`` of them.
        planner_steps: The planner's step budget (``budget``).
        return_fraction: Share of the pre-change return to reach (``return``).
        error_tolerance: Relative excess over the pre-change error accepted
            (``model_error``).

    Examples:
        >>> rule = SwitchBack(["budget"], planner_steps=2500)
        >>> rule(SlowPhase(change_step=1000, step=3500))
        True
    """

    criteria: Sequence[str] = field(default_factory=lambda: ["budget"])
    combine: str = "any"
    planner_steps: int = 10_000
    return_fraction: float = 0.9
    error_tolerance: float = 0.2

    def __post_init__(self) -> None:
        # a bad rule fails where it is made, not at the first switch-back hours later
        unknown = [c for c in self.criteria if c not in _CRITERIA]
        if unknown or not self.criteria:
            raise ValueError(
                f"SwitchBack: criteria must be one or more of {list(_CRITERIA)}, got "
                f"{list(self.criteria)!r}"
            )
        _check_combine(self.combine, "SwitchBack")

    def __call__(self, phase: SlowPhase) -> bool:
        """Whether the slow phase is over."""
        return should_switch_back(
            phase,
            self.criteria,
            combine=self.combine,
            planner_steps=self.planner_steps,
            return_fraction=self.return_fraction,
            error_tolerance=self.error_tolerance,
        )
