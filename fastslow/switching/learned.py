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
import dataclasses
import math
from typing import Any

import torch
from tensordict import TensorDictBase

from fastslow import keys
from fastslow.models import GaussianEnsemble
from fastslow.switching.detectors import DetectorTransform, PerEnv, env_count, reset_mask

__all__ = [
    "CusumState",
    "EpisodeErrorDetector",
    "ModelErrorDetector",
    "elite_moments",
    "surprise",
]


@torch.no_grad()
def elite_moments(
    model: GaussianEnsemble, obs: torch.Tensor, action: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The elites' prediction of ``(s' - s, r)`` in env units, each ``[N, D]``.

    Returns:
        ``(mean, aleatoric, epistemic)``: the elites' mean prediction, their mean
        predicted variance and the variance of their means.
    """
    k = model.num_elites
    x = model.normalize_inputs(obs, action)
    mean, logvar = model(x.expand(k, *x.shape), model.elite_idx)
    mean = mean.float() * model.out_std + model.out_mean
    var = torch.exp(logvar.float()) * model.out_std**2
    return mean.mean(0), var.mean(0), mean.var(0, unbiased=False)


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
    pred, aleatoric, epistemic = elite_moments(model, obs, action)
    total = aleatoric + epistemic
    real = torch.cat([next_obs - obs, reward], -1)
    return torch.log(((real - pred) ** 2 / total.clamp_min(1e-12)).mean(-1) + 1e-12)


@dataclasses.dataclass
class CusumState:
    """One env's CUSUM on surprise: its calibration stretch, level, statistic, alarms.

    Examples:
        >>> c = CusumState(threshold=8.0)
        >>> c.cal.append(0.5); c.recalibrate(); c.cal
        []
    """

    cal: list[float] = dataclasses.field(default_factory=list)
    mean: float = 0.0
    std: float = 1.0
    statistic: float = 0.0
    threshold: float = 0.0
    alarms: list[int] = dataclasses.field(default_factory=list)
    seen: int = 0
    #: The current episode's surprise values (:class:`EpisodeErrorDetector`).
    episode: list[float] = dataclasses.field(default_factory=list)

    def recalibrate(self) -> None:
        """Forget the stationary level (after an alarm, or a refitted model)."""
        self.cal, self.mean, self.std, self.statistic = [], 0.0, 1.0, 0.0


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
        #: Each env's CUSUM (:class:`CusumState`); env 0's is read by the attributes below.
        self.envs: PerEnv[CusumState] = PerEnv(
            lambda: CusumState(threshold=min_threshold), lambda c: c.seen == 0 and not c.episode
        )

    # env 0's state, the one env of an unbatched env
    statistic = property(lambda self: self.envs[0].statistic)
    threshold = property(lambda self: self.envs[0].threshold)
    alarms = property(lambda self: self.envs[0].alarms)
    seen = property(lambda self: self.envs[0].seen)

    def get_extra_state(self) -> dict[str, Any]:  # noqa: D102 (nn.Module state hook)
        return {"envs": [dataclasses.asdict(c) for c in self.envs]}

    def set_extra_state(self, state: dict[str, Any]) -> None:  # noqa: D102
        if "envs" not in state:  # one env's flat state, before per-env state
            state = {"envs": [{k.lstrip("_"): v for k, v in state.items()}]}
        self.envs.replace([CusumState(**copy.deepcopy(c)) for c in state["envs"]])

    def recalibrate(self) -> None:
        """Forget every env's stationary level (e.g. after the model was refitted)."""
        for c in self.envs:
            c.recalibrate()

    @property
    def calibrated(self) -> bool:
        """Whether env 0's stationary level is known."""
        return self._calibrated(self.envs[0])

    def _calibrated(self, c: CusumState) -> bool:
        return len(c.cal) >= self.calibration_steps

    def warm_episodes(self, episode_steps: int) -> int:
        """Recent episodes a warm start replays: enough for ``calibration_steps``."""
        return math.ceil(self.calibration_steps / max(1, episode_steps))

    def _excess(self, c: CusumState, z: float) -> float:
        return min((z - c.mean) / c.std, self.clip) - self.drift

    def update(self, z: float, env: int = 0) -> bool:
        """Feed env ``env`` one surprise value; True if it raises a change."""
        c = self.envs[env]
        c.seen += 1
        if not self._calibrated(c):
            c.cal.append(z)
            if self._calibrated(c):
                t = torch.tensor(c.cal, dtype=torch.float64)
                c.mean, c.std = float(t.mean()), max(float(t.std()), 1e-6)
                # threshold from the stationary data: the largest CUSUM excursion the
                # calibration stretch itself produced, times a margin
                stat, worst = 0.0, 0.0
                for z_cal in c.cal:
                    stat = max(0.0, stat + self._excess(c, z_cal))
                    worst = max(worst, stat)
                c.threshold = max(self.min_threshold, self.margin * worst)
            return False
        c.statistic = max(0.0, c.statistic + self._excess(c, z))
        if c.statistic > c.threshold:
            c.alarms.append(c.seen)
            c.recalibrate()
            return True
        return False

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        n = env_count(tensordict_reset)
        self.envs.resize(n, type(self).__name__)
        return self._write(tensordict_reset, [False] * n, [c.statistic for c in self.envs])

    def _surprise(
        self, tensordict: TensorDictBase, next_tensordict: TensorDictBase
    ) -> list[float | None]:
        """Each env's surprise, or ``None`` without a model or where not finite."""
        n = env_count(next_tensordict)
        self.envs.resize(n, type(self).__name__)
        if self.model is None:
            return [None] * n
        obs, act, nxt, rew = (t.float() for t in self._transitions(tensordict, next_tensordict, n))
        z = surprise(self.model, obs, act, nxt, rew).tolist()
        return [v if math.isfinite(v) else None for v in z]

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        zs = self._surprise(tensordict, next_tensordict)
        flags = [self.update(z, i) if z is not None else False for i, z in enumerate(zs)]
        return self._write(next_tensordict, flags, [c.statistic for c in self.envs])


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

    def warm_episodes(self, episode_steps: int) -> int:
        """Recent episodes a warm start replays: the ``calibration_episodes``."""
        return self.calibration_steps

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        n = env_count(tensordict_reset)
        self.envs.resize(n, type(self).__name__)
        for c, reset in zip(self.envs, reset_mask(tensordict, n), strict=True):
            if reset:
                c.episode = []
        return self._write(tensordict_reset, [False] * n, [c.statistic for c in self.envs])

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        zs = self._surprise(tensordict, next_tensordict)
        n = len(zs)
        done = next_tensordict.get(keys.DONE, None)
        ends = [False] * n if done is None else done.reshape(n, -1).any(-1).tolist()
        flags = []
        for i, (c, z, end) in enumerate(zip(self.envs, zs, ends, strict=True)):
            if z is not None:
                c.episode.append(z)
            flag = False
            if end and c.episode:
                flag = self.update(sum(c.episode) / len(c.episode), i)
                c.episode = []
            flags.append(flag)
        return self._write(next_tensordict, flags, [c.statistic for c in self.envs])
