"""A learned change detector: CUSUM on the model's standardised one-step error.

Beyond the paper, which names change detection as open (Sec. VI). For every real
transition the detector asks the dynamics model how surprising it was:

``z_t = log mean_d ((s'_d - mu_d)^2 / var_d)``

with the elites' mean prediction ``mu`` and total (aleatoric + epistemic) variance
``var``. While the world is stable ``z_t`` fluctuates around a level the detector
calibrates on its first ``calibration_steps`` transitions after each (re)calibration
(mean ``m`` and std ``s``). Page's one-sided CUSUM accumulates the standardised excess,

``S_t = max(0, S_{t-1} + min((z_t - m) / s, clip) - drift)``,

and raises a change when ``S_t > h``; then it resets and recalibrates (the agent refits
the model on the new data). ``drift`` is the smallest shift, in calibration standard
deviations, worth detecting; ``clip`` bounds what one transition can add, so that a
single surprising transition (a wall hit, a contact) cannot raise a change on its own
while a sustained shift still accumulates. Surprise values are autocorrelated within an
episode, so a
textbook threshold alarms falsely; ``h`` is calibrated on the stationary stretch
itself: ``margin`` times the largest excursion the calibration data produced.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import torch
from tensordict import TensorDictBase

from fastslow import keys
from fastslow.models import GaussianEnsemble
from fastslow.switching.detectors import DetectorTransform

__all__ = ["ModelErrorDetector", "surprise"]


@torch.no_grad()
def surprise(
    model: GaussianEnsemble,
    obs: torch.Tensor,
    action: torch.Tensor,
    next_obs: torch.Tensor,
    reward: torch.Tensor,
) -> torch.Tensor:
    """``z = log mean_d(err_d^2 / var_d)`` per transition, ``[N]``.

    Examples:
        >>> m = GaussianEnsemble(2, 1, members=2, elites=2, hidden_size=8)
        >>> surprise(m, torch.zeros(3, 2), torch.zeros(3, 1), torch.zeros(3, 2),
        ...          torch.zeros(3, 1)).shape
        torch.Size([3])
    """
    k = model.num_elites
    x = model.normalize_inputs(obs, action)
    mean, logvar = model(x.expand(k, *x.shape), model.elite_idx)
    mean = mean.float() * model.out_std + model.out_mean
    var = torch.exp(logvar.float()) * model.out_std**2
    pred = mean.mean(0)
    total = var.mean(0) + mean.var(0, unbiased=False)
    real = torch.cat([next_obs - obs, reward], -1)
    return torch.log(((real - pred) ** 2 / total.clamp_min(1e-12)).mean(-1) + 1e-12)


class ModelErrorDetector(DetectorTransform):
    """Flags a change when the model's one-step surprise drifts up (CUSUM).

    Writes ``change`` and ``change_score`` (the CUSUM statistic) like
    :class:`~fastslow.switching.OracleDetector`. Until ``model`` is set, and during
    calibration, it never alarms.

    Args:
        model: The dynamics model (may be set later through :attr:`model`).
        calibration_steps: Transitions used to calibrate the stationary level.
        drift: CUSUM drift ``k`` in calibration standard deviations.
        min_threshold: Lower bound of the CUSUM threshold ``h``.
        margin: ``h`` is ``margin`` times the largest CUSUM excursion of the
            calibration stretch (or ``min_threshold`` if larger).
        clip: The most one transition adds to the statistic, in calibration standard
            deviations.

    Examples:
        >>> det = ModelErrorDetector(calibration_steps=3)
        >>> [det.update(z) for z in (0.0, 0.1, -0.1, 0.0, 9.0, 9.0, 9.0)]
        [False, False, False, False, False, False, True]
    """

    def __init__(
        self,
        model: GaussianEnsemble | None = None,
        *,
        calibration_steps: int = 2000,
        drift: float = 0.25,
        min_threshold: float = 8.0,
        margin: float = 1.2,
        clip: float = 3.0,
    ) -> None:
        super().__init__(
            in_keys=[keys.OBSERVATION, keys.ACTION], out_keys=[keys.CHANGE, keys.CHANGE_SCORE]
        )
        self.model = model
        self.calibration_steps, self.drift = calibration_steps, drift
        self.min_threshold, self.margin, self.clip = min_threshold, margin, clip
        self.threshold = min_threshold
        self.recalibrate()
        self.alarms: list[int] = []
        self.seen = 0

    def get_extra_state(self) -> dict[str, Any]:  # noqa: D102 (nn.Module state hook)
        return {
            k: copy.deepcopy(getattr(self, k))
            for k in ("_cal", "_mean", "_std", "statistic", "threshold", "alarms", "seen")
        }

    def set_extra_state(self, state: dict[str, Any]) -> None:  # noqa: D102
        for k, v in state.items():
            setattr(self, k, copy.deepcopy(v))

    def recalibrate(self) -> None:
        """Forget the stationary level (e.g. after the model was refitted)."""
        self._cal: list[float] = []
        self._mean = 0.0
        self._std = 1.0
        self.statistic = 0.0

    @property
    def calibrated(self) -> bool:
        """Whether the stationary level is known."""
        return len(self._cal) >= self.calibration_steps

    def _excess(self, z: float) -> float:
        return min((z - self._mean) / self._std, self.clip) - self.drift

    def update(self, z: float) -> bool:
        """Feed one surprise value; True if it raises a change."""
        self.seen += 1
        if not self.calibrated:
            self._cal.append(z)
            if self.calibrated:
                t = torch.tensor(self._cal, dtype=torch.float64)
                self._mean, self._std = float(t.mean()), max(float(t.std()), 1e-6)
                # threshold from the stationary data: the largest CUSUM excursion the
                # calibration stretch itself produced, times a margin
                stat, worst = 0.0, 0.0
                for z_cal in self._cal:
                    stat = max(0.0, stat + self._excess(z_cal))
                    worst = max(worst, stat)
                self.threshold = max(self.min_threshold, self.margin * worst)
            return False
        self.statistic = max(0.0, self.statistic + self._excess(z))
        if self.statistic > self.threshold:
            self.alarms.append(self.seen)
            self.recalibrate()
            return True
        return False

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        return self._write(tensordict_reset, False, self.statistic)

    def _surprise(
        self, tensordict: TensorDictBase, next_tensordict: TensorDictBase
    ) -> float | None:
        """The transition's surprise, or ``None`` without a model or if not finite."""
        if self.model is None:
            return None
        obs = tensordict.get(keys.OBSERVATION).reshape(1, -1).float()
        act = tensordict.get(keys.ACTION).reshape(1, -1).float()
        nxt = next_tensordict.get(keys.OBSERVATION).reshape(1, -1).float()
        rew = next_tensordict.get(keys.REWARD).reshape(1, -1).float()
        z = float(surprise(self.model, obs, act, nxt, rew)[0])
        return z if math.isfinite(z) else None

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        z = self._surprise(tensordict, next_tensordict)
        flag = self.update(z) if z is not None else False
        return self._write(next_tensordict, flag, self.statistic)


class EpisodeErrorDetector(ModelErrorDetector):
    """CUSUM on the model's mean surprise per episode: fewer false alarms than per step.

    Per-step surprise is autocorrelated and heavy-tailed (a contact or a wall hit is one
    surprising transition, a whole episode near a wall many); on the point mass the
    per-step detector raised 4 false alarms in 24,000 stationary steps (8 seeds). This
    one averages ``z_t`` over each episode and runs the same clipped CUSUM on episode
    means, calibrated on the first ``calibration_episodes`` episodes; it decides where
    the agent decides anyway, at episode ends, and writes the flag on an episode's last
    transition. Measured on ``fastslow/PointMass-v0`` (docs/fast_slow.md): no false alarm
    in 30,000 stationary steps (12 seeds), changes of gravity from 9.81 to 3 or 15
    flagged 100-250 steps (2-5 episodes) after they happened.

    Args:
        model: The dynamics model (may be set later through :attr:`model`).
        calibration_episodes: Episodes used to calibrate the stationary level.
        drift: CUSUM drift in calibration standard deviations (of episode means).
        min_threshold: Lower bound of the CUSUM threshold.
        margin: The threshold is ``margin`` times the largest excursion of the
            calibration episodes (or ``min_threshold`` if larger).
        clip: The most one episode adds to the statistic.

    Examples:
        >>> det = EpisodeErrorDetector(calibration_episodes=3, min_threshold=4.0)
        >>> [det.update(z) for z in (0.0, 0.1, -0.1, 0.0, 3.0, 3.0)]
        [False, False, False, False, False, True]
    """

    def __init__(
        self,
        model: GaussianEnsemble | None = None,
        *,
        calibration_episodes: int = 30,
        drift: float = 0.5,
        min_threshold: float = 8.0,
        margin: float = 1.5,
        clip: float = 3.0,
    ) -> None:
        super().__init__(
            model,
            calibration_steps=calibration_episodes,
            drift=drift,
            min_threshold=min_threshold,
            margin=margin,
            clip=clip,
        )
        self._episode: list[float] = []

    def get_extra_state(self) -> dict[str, Any]:
        return {**super().get_extra_state(), "_episode": list(self._episode)}

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        self._episode = []
        return self._write(tensordict_reset, False, self.statistic)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        flag = False
        z = self._surprise(tensordict, next_tensordict)
        if z is not None:
            self._episode.append(z)
        done = next_tensordict.get(keys.DONE, None)
        if done is not None and bool(done.any()) and self._episode:
            flag = self.update(sum(self._episode) / len(self._episode))
            self._episode = []
        return self._write(next_tensordict, flag, self.statistic)
