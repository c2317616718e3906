"""Switching between the systems: change detectors, switch-back criteria, the policy."""

from fastslow.switching.bias import BiasDetector
from fastslow.switching.criteria import SlowPhase, SwitchBack, should_switch_back
from fastslow.switching.detectors import DetectorTransform, OracleDetector
from fastslow.switching.evidence import EvidenceRecorder
from fastslow.switching.learned import EpisodeErrorDetector, ModelErrorDetector, surprise
from fastslow.switching.mbcd import MBCDDetector, mbcd_evidence
from fastslow.switching.persistence import PersistenceDetector
from fastslow.switching.policy import FastSlowPolicy
from fastslow.switching.rescored import RescoredDetector
from fastslow.switching.warm import WarmStart, held_out_transitions, warm_start
from fastslow.switching.watch import DetectorWatch

__all__ = [
    "BiasDetector",
    "DetectorTransform",
    "DetectorWatch",
    "EpisodeErrorDetector",
    "EvidenceRecorder",
    "FastSlowPolicy",
    "MBCDDetector",
    "ModelErrorDetector",
    "OracleDetector",
    "PersistenceDetector",
    "RescoredDetector",
    "SlowPhase",
    "SwitchBack",
    "WarmStart",
    "held_out_transitions",
    "mbcd_evidence",
    "should_switch_back",
    "surprise",
    "warm_start",
]
