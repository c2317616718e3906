"""The fast system: SAC on TorchRL, MBPO branch rollouts, done functions."""

from fastslow.sac.loss import FastSACLoss
from fastslow.sac.mbpo import branch_rollouts
from fastslow.sac.networks import FastActor, SACModules, make_sac
from fastslow.sac.replay import FastSoftUpdate, Transitions, sample_transitions, samples_directly
from fastslow.sac.termination import DONE_FNS, done_fn_for
from fastslow.sac.update import SACUpdate

__all__ = [
    "DONE_FNS",
    "FastActor",
    "FastSACLoss",
    "FastSoftUpdate",
    "SACModules",
    "SACUpdate",
    "Transitions",
    "branch_rollouts",
    "done_fn_for",
    "make_sac",
    "sample_transitions",
    "samples_directly",
]
