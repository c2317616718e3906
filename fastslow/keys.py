"""Every TensorDict key name fastslow reads or writes, in one place.

Modules, transforms and agents import their keys from here; nothing else spells a key
as a bare string. The names that TorchRL already fixes (``observation``, ``action``,
``reward``, ``done``…) are repeated here so that a reader finds the whole vocabulary of
a fastslow TensorDict on one page.

Examples:
    >>> from fastslow import keys
    >>> keys.OBSERVATION, keys.NEXT
    ('observation', 'next')
    >>> keys.dynamics("gravity")
    ('dynamics', 'gravity')
"""

from __future__ import annotations

from typing import Final

# --- TorchRL's standard names -------------------------------------------------------
OBSERVATION: Final = "observation"
ACTION: Final = "action"
REWARD: Final = "reward"
DONE: Final = "done"
TERMINATED: Final = "terminated"
TRUNCATED: Final = "truncated"
NEXT: Final = "next"

# --- written by the standard transforms of ``make_env`` -----------------------------
STEP_COUNT: Final = "step_count"  #: StepCounter: steps since the episode started.
EPISODE_RETURN: Final = "episode_reward"  #: RewardSum: return accumulated so far.
IS_INIT: Final = "is_init"  #: InitTracker: True on the first step of an episode.

# --- the SAC actor's distribution parameters (TorchRL's ProbabilisticActor) --------
LOC: Final = "loc"
SCALE: Final = "scale"

# --- written by fastslow ------------------------------------------------------------
DYNAMICS: Final = "dynamics"  #: DynamicsShift: sub-TensorDict of physical parameters.
MEMBER: Final = "member"  #: Ensemble member that predicts a particle (fixed_member mode).
PLANNER: Final = "planner"  #: PlannerPolicy: sub-TensorDict of planning diagnostics.
MODE: Final = "mode"  #: FastSlowPolicy: which system acted, an index into MODES.
MODES: Final = ("fast", "slow")  #: Names of the systems, by MODE index.
CHANGE: Final = "change"  #: Change detectors: True on the step a change is detected.
CHANGE_SCORE: Final = "change_score"  #: Change detectors: the detection statistic.
#: Watching detectors (DetectorWatch): ``(WATCH, <name>, CHANGE)`` and ``(..., CHANGE_SCORE)``.
WATCH: Final = "watch"
COLLECTED_AT: Final = "collected_at"  #: Global real step at which a transition was taken.
EPISODE: Final = "episode"  #: A replayed D_real row's episode index (fastslow.switching.warm).


def dynamics(param: str) -> tuple[str, str]:
    """Key of one physical parameter written by :class:`~fastslow.envs.DynamicsShift`.

    Args:
        param: A parameter name such as ``"gravity"``.

    Returns:
        The nested key ``("dynamics", param)``.
    """
    return (DYNAMICS, param)


#: The entries of one transition that replay buffers keep and SAC and the model read.
TRANSITION: Final = (
    OBSERVATION,
    ACTION,
    (NEXT, OBSERVATION),
    (NEXT, REWARD),
    (NEXT, DONE),
    (NEXT, TERMINATED),
)
