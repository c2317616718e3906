"""MBCD's change detector (Alegre et al., AAMAS 2021), as a TorchRL transform.

The baseline the learned-detector issue measures ours against: the detector of
Model-Based Context Detection (``LucasAlegre/mbcd``, ``mbcd/mbcd.py``), re-written on
our :class:`~fastslow.models.GaussianEnsemble`. For each real transition ``x = (s' - s,
r)`` the ensemble's members' Gaussians are moment-matched into one predictive Gaussian
``N(mu, sigma^2)`` (``sigma^2 = mean_m(mu_m^2 + var_m) - mu^2 + 1e-6`` per dimension,
in the env's units), and the transition is scored by the log-likelihood ratio of an
explicit alternative — the same Gaussian with its mean shifted by ``num_stds``
standard deviations in every dimension — against it. Both log-densities are floored as
MBCD floors them (``log(exp(l) + 1e-8)``), so

``llr_t = log(p_alt + 1e-8) - log(p_model + 1e-8)``,

which for densities above the floor is ``1/2 sum_d (z_d^2 - num_stds^2)`` with ``z_d =
(x_d - mu_d) / sigma_d``. Page's CUSUM ``S_t = max(0, S_{t-1} + llr_t)`` raises a change
when ``S_t > threshold``. Evidence is accumulated only behind MBCD's two gates: the
ensemble agrees (``||std_m(mu_m)||_2 < max_std``: a novel state, where the members
disagree, is not evidence of a change) and the current context has run ``min_steps``
steps (every real step counts, from the env's first, as in MBCD; a run started from
another run's checkpoint continues its count). After a change the statistic and the
context's step count start again.

MBCD's own use differs in what follows a change (it starts a new model and keeps one
per context; the fast-slow agent refits its one model), not in the detector. Its
defaults for HalfCheetah (``experiments/mbcd_run.py``): ``threshold=100``,
``max_std=0.5``, ``num_stds=2``; ``min_steps=5000`` (``mbcd.py``). Its ensemble is all
members of the model (5, of which 2 elites, 4 hidden layers of 200); ours uses all
members of ours.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import torch
from tensordict import TensorDictBase

from fastslow import keys
from fastslow.models import GaussianEnsemble
from fastslow.switching.detectors import DetectorTransform, PerEnv, env_count

__all__ = ["MBCDDetector", "MBCDState", "mbcd_evidence"]

_LOG_FLOOR = math.log(1e-8)


@torch.no_grad()
def mbcd_evidence(
    model: GaussianEnsemble,
    obs: torch.Tensor,
    action: torch.Tensor,
    next_obs: torch.Tensor,
    reward: torch.Tensor,
    num_stds: float = 2.0,
) -> tuple[torch.Tensor, torch.Tensor]:
    """MBCD's per-transition log-likelihood ratio and the ensemble's disagreement.

    Args:
        model: The dynamics model (all members are used, as MBCD does).
        obs: Observations ``[N, obs_dim]``.
        action: Actions ``[N, act_dim]``.
        next_obs: Next observations ``[N, obs_dim]``.
        reward: Rewards ``[N, 1]``.
        num_stds: The alternative's mean shift, in predictive standard deviations.

    Returns:
        ``(llr, disagreement)``, each ``[N]``: the floored log-likelihood ratio of the
        shifted alternative against the model, and ``||std_m(mu_m)||_2`` (env units).

    Examples:
        >>> m = GaussianEnsemble(2, 1, members=3, elites=2, hidden_size=8)
        >>> llr, dis = mbcd_evidence(m, torch.zeros(4, 2), torch.zeros(4, 1),
        ...                          torch.zeros(4, 2), torch.zeros(4, 1))
        >>> llr.shape, dis.shape
        (torch.Size([4]), torch.Size([4]))
    """
    x = model.normalize_inputs(obs.float(), action.float())
    mean, logvar = model(x.expand(model.members, *x.shape))
    mean = mean.double() * model.out_std.double() + model.out_mean.double()
    var = torch.exp(logvar.double()) * model.out_std.double() ** 2
    mu = mean.mean(0)
    sigma2 = (mean**2 + var).mean(0) - mu**2 + 1e-6
    real = torch.cat([next_obs - obs, reward], -1).double()
    k = real.shape[-1]
    base = k * math.log(2 * math.pi) + torch.log(sigma2).sum(-1)
    log_model = -0.5 * (base + ((real - mu) ** 2 / sigma2).sum(-1))
    log_alt = -0.5 * (base + k * num_stds**2)
    floor = torch.full_like(log_model, _LOG_FLOOR)
    llr = torch.logaddexp(log_alt, floor) - torch.logaddexp(log_model, floor)
    disagreement = torch.linalg.vector_norm(mean.std(0, unbiased=False), dim=-1)
    return llr.float(), disagreement.float()


@dataclasses.dataclass
class MBCDState:
    """One env's MBCD CUSUM: the statistic, the context's step count, alarms."""

    statistic: float = 0.0
    context_steps: int = 0
    alarms: list[int] = dataclasses.field(default_factory=list)
    seen: int = 0


class MBCDDetector(DetectorTransform):
    """MBCD's CUSUM on a shifted-Gaussian likelihood ratio, behind its novelty gate.

    Writes ``change`` and ``change_score`` (the CUSUM statistic) like the other
    detectors. Until ``model`` is set it never alarms. State per env
    (:mod:`fastslow.switching.detectors`).

    Args:
        model: The dynamics model (may be set later through :attr:`model`).
        threshold: CUSUM threshold (MBCD on HalfCheetah: 100).
        num_stds: The alternative's mean shift in predictive standard deviations.
        max_std: Evidence counts only where ``||std_m(mu_m)||_2`` is below this.
        min_steps: Evidence counts only after this many steps of the current context.

    Examples:
        >>> det = MBCDDetector(threshold=5.0, min_steps=2)
        >>> [det.update(llr, 0.0) for llr in (9.0, 9.0, 1.0, 3.0, 2.5)]
        [False, False, False, False, True]
        >>> det.update(100.0, disagreement=1.0)  # the members disagree: no evidence
        False
    """

    def __init__(
        self,
        model: GaussianEnsemble | None = None,
        *,
        threshold: float = 100.0,
        num_stds: float = 2.0,
        max_std: float = 0.5,
        min_steps: int = 5000,
    ) -> None:
        super().__init__(
            in_keys=[keys.OBSERVATION, keys.ACTION], out_keys=[keys.CHANGE, keys.CHANGE_SCORE]
        )
        self.model = model
        self.threshold, self.num_stds = threshold, num_stds
        self.max_std, self.min_steps = max_std, min_steps
        #: Each env's CUSUM (:class:`MBCDState`); env 0's is read by the attributes below.
        self.envs: PerEnv[MBCDState] = PerEnv(MBCDState, lambda c: c.seen == 0)
        self._continued: int | None = None  # continue_context's count, for later envs

    # env 0's state, the one env of an unbatched env
    statistic = property(lambda self: self.envs[0].statistic)
    context_steps = property(lambda self: self.envs[0].context_steps)
    alarms = property(lambda self: self.envs[0].alarms)
    seen = property(lambda self: self.envs[0].seen)

    def get_extra_state(self) -> dict[str, Any]:  # noqa: D102 (nn.Module state hook)
        return {"envs": [dataclasses.asdict(c) for c in self.envs]}

    def set_extra_state(self, state: dict[str, Any]) -> None:  # noqa: D102
        if "envs" not in state:  # one env's flat state, before per-env state
            state = {"envs": [state]}
        self.envs.replace([MBCDState(**{**c, "alarms": list(c["alarms"])}) for c in state["envs"]])

    def continue_context(self, steps: int) -> None:
        """Count ``steps`` already taken in every env's context (``run.init_from``).

        A run that starts from another run's checkpoint continues that run's context, as
        MBCD's own ``load`` does (it sets the count past ``min_steps``).
        """
        for c in self.envs:
            c.context_steps = steps
        self._continued = steps

    def recalibrate(self) -> None:
        """Start a new context in every env: statistics and step counts restart."""
        for c in self.envs:
            c.statistic, c.context_steps = 0.0, 0

    def update(self, llr: float, disagreement: float, env: int = 0) -> bool:
        """Feed env ``env`` one transition's evidence; True if it raises a change.

        MBCD's order: the gate reads the step count before this transition is counted.
        """
        c = self.envs[env]
        c.seen += 1
        if disagreement < self.max_std and c.context_steps > self.min_steps:
            c.statistic = max(0.0, c.statistic + llr)
        c.context_steps += 1
        if c.statistic > self.threshold:
            c.alarms.append(c.seen)
            c.statistic, c.context_steps = 0.0, 0
            return True
        return False

    def _resize(self, n: int) -> None:
        fresh = len(self.envs) != n
        self.envs.resize(n, "MBCDDetector")
        if fresh and self._continued is not None:
            for c in self.envs:  # a continued context holds for each env
                c.context_steps = self._continued

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        n = env_count(tensordict_reset)
        self._resize(n)
        return self._write(tensordict_reset, [False] * n, [c.statistic for c in self.envs])

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        n = env_count(next_tensordict)
        self._resize(n)
        llr, dis = [math.nan] * n, [math.nan] * n
        if self.model is not None:
            obs, act, nxt, rew = self._transitions(tensordict, next_tensordict, n)
            llr_t, dis_t = mbcd_evidence(self.model, obs, act, nxt, rew.float(), self.num_stds)
            llr, dis = llr_t.tolist(), dis_t.tolist()
        flags = []
        for i, c in enumerate(self.envs):
            if math.isfinite(llr[i]):
                flags.append(self.update(llr[i], dis[i], i))
            else:  # no model yet (or no finite score): the step still counts in the context
                c.seen += 1
                c.context_steps += 1
                flags.append(False)
        return self._write(next_tensordict, flags, [c.statistic for c in self.envs])
