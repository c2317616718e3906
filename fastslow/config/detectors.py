"""The ``switching`` section and its detectors' subsections (mbcd, learned, bias, ...)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from fastslow.config.fields import _f


@dataclass
class MBCDConfig:
    """MBCD's change detector (fastslow.switching.MBCDDetector; Alegre et al. 2021)."""

    threshold: float = _f(100.0, help="CUSUM threshold (MBCD on HalfCheetah: 100).", gt=0)
    num_stds: float = _f(
        2.0, help="The alternative's mean shift, in predictive standard deviations.", gt=0
    )
    max_std: float = _f(
        0.5,
        help="Novelty gate: evidence counts only where the members' predicted means "
        "disagree by less than this (norm of their std, env units).",
        gt=0,
    )
    min_steps: int = _f(
        5000, help="Evidence counts only after this many steps of the current context.", ge=0
    )


@dataclass
class LearnedDetectorConfig:
    """The episode-surprise CUSUM detector (fastslow.switching.EpisodeErrorDetector)."""

    drift: float = _f(
        0.5, help="CUSUM drift, in calibration standard deviations of episode means.", ge=0
    )
    min_threshold: float = _f(8.0, help="Lower bound of the CUSUM threshold.", gt=0)
    margin: float = _f(
        1.5,
        help="The threshold is margin x the largest excursion of the calibration episodes "
        "(or min_threshold if larger).",
        gt=0,
    )
    clip: float = _f(3.0, help="The most one episode adds to the statistic.", gt=0)


def _gate() -> float:
    """The residual detectors' novelty gate (``switching.bias`` and ``.persistent``)."""
    return _f(
        1.0,
        help="A transition counts where the elites' disagreement over the noise they "
        "predict (mean epistemic / aleatoric variance) is below this.",
        gt=0,
    )


def _min_share() -> float:
    """The residual detectors' least share of gated transitions in a scored episode."""
    return _f(
        0.5, help="Episodes with a smaller share of gated transitions are skipped.", ge=0, le=1
    )


@dataclass
class BiasDetectorConfig:
    """The residual-bias CUSUM detector (fastslow.switching.BiasDetector)."""

    calibration_episodes: int = _f(
        10,
        help="Scored episodes that make the reference level: those before the newest "
        "`lag` earlier ones (so the first decision comes after calibration_episodes + lag "
        "scored episodes, and after each alarm again).",
        ge=2,
    )
    lag: int = _f(
        5,
        help="The newest earlier episodes kept out of the reference: it follows a learning "
        "agent's slow drift while a change, faster, accumulates.",
        ge=0,
    )
    gate: float = _gate()
    min_share: float = _min_share()
    drift: float = _f(
        2.0,
        help="CUSUM drift, in calibration standard deviations (chosen on the logged "
        "HalfCheetah evidence: benchmarks/bias_grid.py, docs/fast_slow.md).",
        ge=0,
    )
    min_threshold: float = _f(10.0, help="Lower bound of the CUSUM threshold.", gt=0)
    margin: float = _f(
        1.5,
        help="The threshold is margin x the largest excursion of the calibration episodes "
        "(or min_threshold if larger).",
        gt=0,
    )
    clip: float = _f(
        9.0,
        help="The most one episode adds to a CUSUM is clip - drift: with the defaults "
        "one episode never crosses min_threshold, two saturated ones do.",
        gt=0,
    )


@dataclass
class PersistenceDetectorConfig:
    """The residual-bias persistence detector (fastslow.switching.PersistenceDetector)."""

    calibration_episodes: int = _f(
        30,
        help="Scored episodes that make the reference level: those before the newest "
        "`lag` earlier ones (the first decision comes after calibration_episodes + lag + 1 "
        "scored episodes, and after each alarm again).",
        ge=2,
    )
    lag: int = _f(5, help="The newest earlier episodes kept out of the reference.", ge=0)
    gate: float = _gate()
    min_share: float = _min_share()
    threshold: float = _f(
        4.1,
        help="A change where, in some dimension, two consecutive scored episodes' "
        "standardised mean residuals have the same sign and both exceed this (chosen on "
        "the logged HalfCheetah evidence of seeds 0-11: benchmarks/persistence_replay.py, "
        "docs/fast_slow.md).",
        gt=0,
    )


@dataclass
class RescoredDetectorConfig:
    """The re-scored persistence detector (fastslow.switching.RescoredDetector)."""

    calibration_episodes: int = _f(
        30,
        help="Recorded episodes before the decided pair that make the reference, re-scored "
        "with the pair by the model of the pair's start (the first decision comes "
        "calibration_episodes + 2 episodes after the model is fitted, and after each "
        "alarm again).",
        ge=2,
    )
    gate: float = _gate()
    min_share: float = _f(
        0.5,
        help="An episode with a smaller share of gated transitions carries no evidence: a "
        "pair holding one is not decided, a reference episode is left out (its place in the "
        "window stays).",
        ge=0,
        le=1,
    )
    min_reference: int = _f(
        15, help="The fewest reference episodes with evidence that a decision needs.", ge=2
    )
    threshold: float = _f(
        4.0,
        help="A change where, in some dimension, the last two episodes' standardised mean "
        "residuals have the same sign and both exceed this (chosen on the re-scored "
        "checkpoints of seeds 8-20: benchmarks/rescored_checkpoints.py, docs/fast_slow.md).",
        gt=0,
    )
    calibration_decisions: int = _f(
        20,
        help="After the first fit and after each alarm, this many decisions raise no alarm; "
        "they, and then the newest this many, set the adaptive threshold (margin).",
        ge=0,
    )
    margin: float = _f(
        1.5,
        help="The threshold is at least margin x the largest statistic of the last "
        "calibration_decisions decisions (0: threshold alone; chosen after the fixed "
        "threshold's false alarms early in seeds 21-22's pretrainings: "
        "benchmarks/results/rescored-prediction.txt).",
        ge=0,
    )
    support_quantile: float | None = _f(
        None,
        help="The support gate (experimental; null: off): a pair's transition counts only "
        "where its observation is no farther from the reference's observations than this "
        "quantile of the reference's own distances to other reference episodes (chosen "
        "after seed 27's false alarm on a cheetah on its back: benchmarks/rescored_support.py, "
        "docs/fast_slow.md).",
        gt=0,
        le=1,
    )
    support_stride: int = _f(
        5,
        help="The support gate compares with every support_stride-th reference observation.",
        ge=1,
    )
    support_min_share: float = _f(
        0.1,
        help="With the support gate, a pair episode with a smaller share of transitions both "
        "gated and inside the reference's support carries no evidence.",
        ge=0,
        le=1,
    )
    support_episodes: int = _f(
        1,
        help="With the support gate, a pair's observation is inside only where observations "
        "of at least this many distinct reference episodes lie within the gate's radius "
        "(experimental; 1: the nearest one alone): states the policy visits steadily "
        "(benchmarks/rescored_dense.py, docs/fast_slow.md).",
        ge=1,
    )
    match_neighbours: int | None = _f(
        None,
        help="Matched residuals (experimental; null: off): an episode's evidence is the mean "
        "over its gated transitions of the residual less the mean residual of this many "
        "nearest gated reference transitions of other episodes in standardised (observation, "
        "action), so that a policy visiting other reference states moves it less (chosen "
        "after seed 2's false alarm as its SAC began to run: benchmarks/rescored_matched.py, "
        "docs/fast_slow.md).",
        ge=1,
    )
    match_stride: int = _f(
        5,
        help="Matched residuals compare with every match_stride-th gated reference transition.",
        ge=1,
    )

    def _check(self) -> list[tuple[str, str]]:
        out = []
        for name in ("min_reference", "support_episodes"):
            if getattr(self, name) > self.calibration_episodes:
                out.append(
                    (
                        name,
                        f"{getattr(self, name)} exceeds calibration_episodes "
                        f"({self.calibration_episodes})",
                    )
                )
        if self.support_episodes > 1 and self.support_quantile is None:
            out.append(("support_episodes", "needs the support gate (a support_quantile)"))
        return out


@dataclass
class SwitchingConfig:
    """When to switch from fast to slow and back (Algorithm 1)."""

    detector: Literal["oracle", "learned", "mbcd", "bias", "persistent", "rescored"] = _f(
        "oracle",
        help="Change detector: `oracle` reads the env.shifts schedule (the paper's "
        "setting); `learned` runs a CUSUM on the model's mean surprise per episode "
        "(beyond the paper; fastslow.switching.EpisodeErrorDetector); `mbcd` is MBCD's "
        "likelihood-ratio CUSUM behind a novelty gate (fastslow.switching.MBCDDetector, "
        "the published baseline; its keys: switching.mbcd); `bias` runs per-dimension "
        "CUSUMs on each episode's novelty-gated mean signed residual (beyond the paper; "
        "fastslow.switching.BiasDetector; its keys: switching.bias); `persistent` alarms "
        "where one dimension's standardised residual bias keeps its sign over two "
        "episodes (beyond the paper, experimental; fastslow.switching.PersistenceDetector; "
        "its keys: switching.persistent); `rescored` applies that rule to evidence one "
        "lagged model scores, its reference re-scored with the pair (beyond the paper, "
        "experimental; fastslow.switching.RescoredDetector; its keys: switching.rescored).",
        paper="Sec. IV-D (oracle); Sec. VI names detection as open",
    )
    watch: list[Literal["learned", "mbcd", "bias", "persistent", "rescored", "evidence"]] = _f(
        factory=list,
        help="Detectors that only watch the training env, beside the agent's own, on any "
        "model-based agent: each scores every real transition with the agent's model, "
        "acts on nothing and logs watch/<name>/alarms, alarm_at and score per episode "
        "(fastslow.switching.DetectorWatch; how detectors are measured, "
        "docs/fast_slow.md). Each kind's settings are its own section's (switching.mbcd, "
        "switching.learned with switching.calibration_episodes, switching.bias, "
        "switching.persistent, switching.rescored). "
        "`evidence` never alarms: it logs each episode's mean signed residuals, novelty "
        "and surprise (fastslow.switching.EvidenceRecorder), to design detectors on.",
    )
    warm_start: bool = _f(
        True,
        help="A run that starts from another run's checkpoint (run.init_from) calibrates "
        "its learned detectors (the agent's and the watching ones; those it does not "
        "continue, switching.continue_detectors) on the held-out "
        "transitions of the restored D_real's last episodes, scored by the restored "
        "model, instead of on its own first episodes (which, in the Figs. 6-7 protocol, "
        "already follow the change). Needs model.holdout_split: fixed "
        "(fastslow.switching.warm; docs/fast_slow.md).",
    )
    continue_detectors: bool = _f(
        True,
        help="A run from run.init_from whose checkpoint holds a watching detector "
        "(the pretraining ran with switching.watch) continues it where it stood: the "
        "watcher of the same name, and the agent's own detector of the same kind, "
        "instead of a warm start; only where the detector's settings are the "
        "pretraining's (docs/fast_slow.md).",
    )
    mbcd: MBCDConfig = _f(factory=MBCDConfig, help="MBCD detector (switching.detector: mbcd).")
    bias: BiasDetectorConfig = _f(
        factory=BiasDetectorConfig, help="Residual-bias detector (switching.detector: bias)."
    )
    persistent: PersistenceDetectorConfig = _f(
        factory=PersistenceDetectorConfig,
        help="Persistence detector (switching.detector: persistent).",
    )
    rescored: RescoredDetectorConfig = _f(
        factory=RescoredDetectorConfig,
        help="Re-scored persistence detector (switching.detector: rescored).",
    )
    learned: LearnedDetectorConfig = _f(
        factory=LearnedDetectorConfig,
        help="Learned detector (switching.detector: learned); its calibration length is "
        "switching.calibration_episodes.",
    )
    calibration_episodes: int = _f(
        30,
        help="Learned detector: fast-mode episodes after the first model fit (and after "
        "each detected change) that calibrate the stationary surprise level; no "
        "change is flagged during them. A run from run.init_from continues the "
        "pretraining's calibrated detector of the same kind where it watched "
        "(switching.continue_detectors), else calibrates on the restored D_real's "
        "held-out past (switching.warm_start).",
        ge=2,
    )
    planner_steps: int = _f(
        10_000,
        help="Real steps the planner acts after a change (fixed budget).",
        paper="Sec. IV-D: 10,000",
        ge=0,
    )
    sac_burn_in: int = _f(
        2_500,
        help="Real steps after a change before SAC training resumes.",
        paper="Sec. IV-B/IV-D: 2,500",
        ge=0,
    )
    switch_back: list[Literal["budget", "return", "model_error"]] = _f(
        factory=lambda: ["budget"],
        help="Criteria for returning to fast: `budget` (planner_steps taken), `return` "
        "(planner eval return >= return_fraction x the pre-change return), `model_error` "
        "(one-step model error within error_tolerance of its pre-change level).",
        paper="Sec. III / IV-D",
    )
    combine: Literal["any", "all"] = _f(
        "any", help="Switch back when any (or all) of the switch_back criteria hold."
    )
    return_fraction: float = _f(
        0.9,
        help="Share of the pre-change eval return the planner must reach (`return`).",
        gt=0,
        le=2,
    )
    error_tolerance: float = _f(
        0.2,
        help="Relative excess over the pre-change model error still accepted (`model_error`).",
        ge=0,
    )

    def _check(self) -> list[tuple[str, str]]:
        if len(set(self.watch)) != len(self.watch):
            return [("watch", f"detectors repeat: {self.watch}")]
        if not self.switch_back:
            return [("switch_back", "name at least one criterion: budget, return, model_error")]
        if len(set(self.switch_back)) != len(self.switch_back):
            return [("switch_back", f"criteria repeat: {self.switch_back}")]
        return []
