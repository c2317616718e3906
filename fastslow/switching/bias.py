"""A change detector on the model's signed residual bias, behind a novelty gate.

Beyond the paper, and our answer to the learned-detector issue's question: what tells a
change of dynamics from novel states? A change of gravity makes the model wrong *the same
way* on every transition — its residuals ``r_d = (x_d - mu_d) / sigma_d`` (of ``x = (s' -
s, r)``, elites' mean, total variance; :func:`~fastslow.switching.evidence.residual_evidence`)
take a systematic sign in the dimensions gravity drives (what Fig. 8 measures as bias).
Novel states, which a learning agent keeps visiting, make the model wrong in *varying*
ways, and there the elites disagree. So per episode the detector averages the signed
residuals over the transitions the model knows — novelty ratio
``mean_d(var_epistemic / var_aleatoric)`` below ``gate`` — into one vector ``m`` (an
episode with fewer than ``min_share`` of its transitions known carries no evidence), and
standardises it per dimension, ``u_d = (m_d - a_d) / b_d``, by the mean and spread of a
sliding reference: the ``calibration_episodes`` scored episodes before the newest
``lag`` earlier ones (it follows a learning agent's slow drift; a change, faster,
accumulates before it reaches the reference). A two-sided CUSUM per dimension,
``S+_d = max(0, S+_d + min(u_d, clip) - drift)`` and its mirror, raises a change when
any exceeds the threshold — ``margin`` times the largest excursion of the first
reference window, at least ``min_threshold``, fixed until the next recalibration —
then recalibrates (the first decision comes ``calibration_episodes + lag`` scored
episodes after arming or an alarm). It decides at episode ends, where Algorithm 1
decides anyway.

The per-episode part (:meth:`BiasDetector.update`) reads only the episode's gated mean and
share, exactly what the ``evidence`` watcher logs (``watch/evidence/rg<d>`` and
``gated``), so ``benchmarks/bias_offline.py`` replays the detector on the evidence of
runs already made.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import torch
from tensordict import TensorDictBase

from fastslow import keys
from fastslow.models import GaussianEnsemble
from fastslow.switching.detectors import DetectorTransform, PerEnv, env_count, reset_mask
from fastslow.switching.evidence import residual_evidence

__all__ = ["BiasDetector", "BiasState"]


@dataclasses.dataclass
class BiasState:
    """One env's state: the calibration episodes, the per-dimension CUSUMs, alarms."""

    #: The latest scored episodes' gated mean residuals, newest last
    #: (``calibration_episodes + lag`` kept).
    history: list[list[float]] = dataclasses.field(default_factory=list)
    up: list[float] = dataclasses.field(default_factory=list)
    down: list[float] = dataclasses.field(default_factory=list)
    threshold: float = 0.0
    #: The previous scored episode's standardised mean (since calibration; the
    #: persistence rule of :class:`~fastslow.switching.PersistenceDetector` reads it).
    last: list[float] = dataclasses.field(default_factory=list)
    alarms: list[int] = dataclasses.field(default_factory=list)
    seen: int = 0  # episodes scored
    #: The current episode's gated residual sum, gated count and scored count.
    sum: list[float] = dataclasses.field(default_factory=list)
    gated: int = 0
    scored: int = 0

    @property
    def statistic(self) -> float:
        """The largest of the CUSUMs."""
        return max([*self.up, *self.down], default=0.0)

    def recalibrate(self) -> None:
        """Forget the stationary level and the CUSUMs."""
        self.history, self.up, self.down, self.last = [], [], [], []


class BiasDetector(DetectorTransform):
    """Two-sided CUSUM on each episode's novelty-gated mean signed residual, per dimension.

    Writes ``change`` and ``change_score`` (the largest CUSUM) like the other detectors;
    per-env state (:mod:`fastslow.switching.detectors`); never alarms before ``model``
    is set or while calibrating.

    Args:
        model: The dynamics model (may be set later through :attr:`model`).
        calibration_episodes: Scored episodes that make the reference level.
        lag: The newest episodes kept out of the reference (the reference is the
            ``calibration_episodes`` before them, so it follows a learning agent's slow
            drift while a change, faster, accumulates).
        gate: A transition counts where its novelty ratio is below this.
        min_share: Episodes with a smaller share of gated transitions are skipped.
        drift: CUSUM drift, in calibration standard deviations.
        min_threshold: Lower bound of the threshold.
        margin: The threshold is ``margin`` times the calibration's largest excursion.
        clip: Each episode's standardised component is clipped at this before the drift
            is subtracted, so one episode adds at most ``clip - drift`` to a CUSUM (with
            the defaults 7: one episode never crosses ``min_threshold``, two can).

    Examples:
        >>> det = BiasDetector(calibration_episodes=4, lag=2)
        >>> quiet = [[0.1, 0.0], [-0.1, 0.1], [0.0, -0.1], [0.05, 0.0], [0.0, 0.05]] * 2
        >>> any(det.update(m, share=1.0) for m in quiet)
        False
        >>> [det.update([1.0, 0.0], share=1.0) for _ in range(3)]
        [False, True, False]
    """

    def __init__(
        self,
        model: GaussianEnsemble | None = None,
        *,
        calibration_episodes: int = 10,
        lag: int = 5,
        gate: float = 1.0,
        min_share: float = 0.5,
        drift: float = 2.0,
        min_threshold: float = 10.0,
        margin: float = 1.5,
        clip: float = 9.0,
    ) -> None:
        super().__init__(
            in_keys=[keys.OBSERVATION, keys.ACTION], out_keys=[keys.CHANGE, keys.CHANGE_SCORE]
        )
        self.model = model
        self.calibration_episodes, self.lag = calibration_episodes, lag
        self.gate, self.min_share = gate, min_share
        self.drift, self.min_threshold, self.margin, self.clip = drift, min_threshold, margin, clip
        #: Each env's state (:class:`BiasState`); env 0's is read by the attributes below.
        self.envs: PerEnv[BiasState] = PerEnv(
            lambda: BiasState(threshold=min_threshold), lambda c: c.seen == 0 and not c.scored
        )

    # env 0's state, the one env of an unbatched env
    statistic = property(lambda self: self.envs[0].statistic)
    threshold = property(lambda self: self.envs[0].threshold)
    alarms = property(lambda self: self.envs[0].alarms)

    @property
    def calibrated(self) -> bool:
        """Whether env 0's stationary level is known."""
        return len(self.envs[0].history) >= self.calibration_episodes + self.lag

    def warm_episodes(self, episode_steps: int) -> int:
        """Recent episodes a warm start replays: the reference and the lag."""
        return self.calibration_episodes + self.lag

    def get_extra_state(self) -> dict[str, Any]:  # noqa: D102 (nn.Module state hook)
        return {"envs": [dataclasses.asdict(c) for c in self.envs]}

    def set_extra_state(self, state: dict[str, Any]) -> None:  # noqa: D102
        self.envs.replace([BiasState(**copy.deepcopy(c)) for c in state["envs"]])

    def recalibrate(self) -> None:
        """Forget every env's stationary level (e.g. after the model was refitted)."""
        for c in self.envs:
            c.recalibrate()

    def _standardised(self, reference: list[list[float]], m: Sequence[float]) -> list[float]:
        t = torch.tensor(reference, dtype=torch.float64)
        mean, std = t.mean(0).tolist(), t.std(0).clamp_min(1e-3).tolist()
        return [(v - a) / b for v, a, b in zip(m, mean, std, strict=True)]

    def _step_cusum(self, up: list[float], down: list[float], u: list[float]) -> None:
        for d, v in enumerate(u):
            up[d] = max(0.0, up[d] + min(v, self.clip) - self.drift)
            down[d] = max(0.0, down[d] + min(-v, self.clip) - self.drift)

    def update(self, m: Sequence[float], share: float, env: int = 0) -> bool:
        """Feed env ``env`` one episode's gated mean residual ``m`` and gated ``share``.

        Returns:
            True if it raises a change.
        """
        c = self.envs[env]
        if share < self.min_share or not all(math.isfinite(v) for v in m):
            return False  # the model does not know this episode's states: no evidence
        c.seen += 1
        keep = self.calibration_episodes + self.lag
        ready = len(c.history) >= keep
        # the reference: the `calibration_episodes` episodes before the newest `lag` of
        # the earlier ones (it follows a learning agent's slow drift; a change outruns it)
        reference = c.history[: self.calibration_episodes]
        c.history = [*c.history, list(m)][-keep:]
        if not ready:
            return False
        if self._decide(c, reference, m):
            c.alarms.append(c.seen)
            c.recalibrate()
            return True
        return False

    def _decide(self, c: BiasState, reference: list[list[float]], m: Sequence[float]) -> bool:
        """Step env state ``c`` on episode ``m`` against ``reference``; True: a change."""
        if not c.up:  # just calibrated: the threshold from the reference's own excursion
            up, down, worst = [0.0] * len(m), [0.0] * len(m), 0.0
            for row in reference:
                self._step_cusum(up, down, self._standardised(reference, row))
                worst = max(worst, *up, *down)
            c.threshold = max(self.min_threshold, self.margin * worst)
            c.up, c.down = [0.0] * len(m), [0.0] * len(m)
        self._step_cusum(c.up, c.down, self._standardised(reference, m))
        return c.statistic > c.threshold

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        n = env_count(tensordict_reset)
        self.envs.resize(n, type(self).__name__)
        for c, reset in zip(self.envs, reset_mask(tensordict, n), strict=True):
            if reset:
                c.sum, c.gated, c.scored = [], 0, 0
        return self._write(tensordict_reset, [False] * n, [c.statistic for c in self.envs])

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        n = env_count(next_tensordict)
        self.envs.resize(n, type(self).__name__)
        if self.model is not None:
            obs, act, nxt, rew = self._transitions(tensordict, next_tensordict, n)
            residual, novelty = residual_evidence(self.model, obs, act, nxt, rew)
            for c, r, nov in zip(self.envs, residual.double(), novelty.tolist(), strict=True):
                if not (math.isfinite(nov) and bool(torch.isfinite(r).all())):
                    continue
                c.scored += 1
                if nov < self.gate:
                    c.gated += 1
                    row = r.tolist()
                    c.sum = row if not c.sum else [a + b for a, b in zip(c.sum, row, strict=True)]
        done = next_tensordict.get(keys.DONE, None)
        ends = [False] * n if done is None else done.reshape(n, -1).any(-1).tolist()
        flags = []
        for i, (c, end) in enumerate(zip(self.envs, ends, strict=True)):
            flag = False
            if end and c.scored:
                m = [v / c.gated for v in c.sum] if c.gated else [math.nan]
                flag = self.update(m, c.gated / c.scored, i)
            if end:
                c.sum, c.gated, c.scored = [], 0, 0
            flags.append(flag)
        return self._write(next_tensordict, flags, [c.statistic for c in self.envs])
