"""What every agent is to whoever drives it: a policy, a learning step, an eval policy.

An agent is an object built from the library's components. Whoever drives it — the
library's runner (:func:`fastslow.experiments.loop.run_agent`) or a user's own TorchRL
loop — does four things with it:

1. acts with :attr:`Agent.policy` in the training env (a TorchRL ``Collector`` over it,
   acting at random for the first :attr:`Agent.random_steps` steps);
2. hands every collected batch to :meth:`Agent.observe`, which learns from it and
   returns the batch's metrics;
3. evaluates :meth:`Agent.evaluation`'s policy when it likes, and tells the agent the
   result through :meth:`Agent.end_batch` (the fast–slow agent's switch back reads it);
4. saves and restores it with ``state_dict`` / ``load_state_dict``.

Agents know nothing of run directories, loggers, progress bars or recipes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, TypeAlias, runtime_checkable

from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs.utils import RandomPolicy

from fastslow.state import load_into, state_of
from fastslow.timing import Stopwatch

if TYPE_CHECKING:
    from fastslow.models import GaussianEnsemble

__all__ = ["Agent", "AgentBase", "Evaluation", "Policy", "Steps", "last_change"]

#: What an agent acts or is evaluated with: a TensorDict module, or TorchRL's
#: ``RandomPolicy`` (the random agent's; it draws from the env's action spec).
Policy: TypeAlias = TensorDictModuleBase | RandomPolicy


@dataclass
class Evaluation:
    """What to evaluate now, and how.

    Attributes:
        policy: The policy to run in evaluation episodes.
        batched: Run the episodes as one batched env (planner policies: one planning
            call per step for all episodes).
        extra: More metrics for the evaluation's line (e.g. the mode it evaluates).
    """

    policy: Policy
    batched: bool = False
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass
class Steps:
    """An agent's real-step counter (a checkpointed part)."""

    step: int = 0


@runtime_checkable
class Agent(Protocol):
    """The protocol the runner drives (see the module docstring)."""

    #: The policy that acts in the training env.
    policy: Policy
    #: Steps to act at random first (a collector's ``init_random_frames``), or None.
    random_steps: int | None

    @property
    def step(self) -> int:
        """Real steps observed so far."""
        ...

    def observe(self, batch: TensorDictBase) -> dict[str, Any]:
        """Learn from one collected batch; return its metrics (``agent/mode`` among them)."""
        ...

    def evaluation(self) -> Evaluation:
        """The policy to evaluate now."""
        ...

    def end_batch(self, evaluation: dict[str, Any] | None) -> dict[str, Any]:
        """Close the batch after any evaluation; return metrics for a line of their own."""
        ...

    def state_dict(self) -> dict[str, Any]:
        """Everything the agent has learned and drawn."""
        ...

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` into an agent built the same way."""
        ...


class AgentBase:
    """Defaults for the :class:`Agent` protocol; subclasses name their parts.

    A subclass sets :attr:`policy`, keeps its step count in ``self.loop`` (a
    :class:`Steps` or a dataclass subclass of it, checkpointed as the part ``loop``),
    implements :meth:`observe` and :meth:`parts`, and overrides the rest where it differs.

    Attributes:
        timer: Where the agent times its steps (``time/<name>_s``); the runner passes
            its own so that one metrics line holds every timing.
        notes: Human-readable events since the driver last read them (the runner
            prints and clears them).
        evaluate_first: Evaluate once before the first batch (the random agent: its
            curve starts at step 0).
    """

    policy: Policy
    random_steps: int | None = None
    evaluate_first: bool = False
    loop: Steps

    def __init__(self, timer: Stopwatch | None = None) -> None:
        self.timer = timer if timer is not None else Stopwatch()
        self.notes: list[str] = []

    @property
    def step(self) -> int:
        """Real steps observed so far."""
        return int(self.loop.step)

    def parts(self) -> dict[str, Any]:
        """The agent's stateful parts by name, in restore order (checkpoint sections)."""
        raise NotImplementedError

    def observe(self, batch: TensorDictBase) -> dict[str, Any]:
        """Learn from one collected batch; return its metrics."""
        raise NotImplementedError

    def evaluation(self) -> Evaluation:
        """The policy to evaluate now (by default the acting one)."""
        return Evaluation(self.policy)

    def begin(self) -> None:
        """Called once after a restore (resume or ``init_from``), before the first batch."""

    def fitted_model(self) -> GaussianEnsemble | None:
        """The agent's dynamics model once fitted (what watching detectors read), else None.

        Model-free agents have none; the model-based ones override this.
        """
        return None

    def held_out_real(self) -> TensorDictBase | None:
        """Real transitions the fitted model never trained on, to warm-start detectors.

        Model-free agents and agents without a fitted model have none; the model-based
        ones return their ``D_real``'s fixed holdout
        (:func:`~fastslow.agents.real_data.held_out_real`).
        """
        return None

    def end_batch(self, evaluation: dict[str, Any] | None) -> dict[str, Any]:
        """Close the batch after any evaluation; nothing to add by default."""
        return {}

    def state_dict(self) -> dict[str, Any]:
        """Each part's state, by name."""
        return {name: state_of(part) for name, part in self.parts().items()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`."""
        for name, part in self.parts().items():
            load_into(part, state[name])


def last_change(shift_steps: Sequence[int], step: int) -> int | None:
    """Global step of the last scheduled shift at or before ``step`` (oracle knowledge).

    Examples:
        >>> last_change([0, 800, 2000], 1000), last_change([800], 500)
        (800, None)
    """
    done = [s for s in shift_steps if 0 < s <= step]
    return max(done) if done else None
