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

import math
from typing import Any

import torch
from tensordict import TensorDictBase

from fastslow import keys
from fastslow.models import GaussianEnsemble
from fastslow.switching.detectors import DetectorTransform

__all__ = ["MBCDDetector", "mbcd_evidence"]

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


class MBCDDetector(DetectorTransform):
    """MBCD's CUSUM on a shifted-Gaussian likelihood ratio, behind its novelty gate.

    Writes ``change`` and ``change_score`` (the CUSUM statistic) like the other
    detectors. Until ``model`` is set it never alarms. One env (the detectors of the
    fast-slow agent watch its single training env).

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
        self.statistic = 0.0
        self.context_steps = 0
        self.alarms: list[int] = []
        self.seen = 0

    def get_extra_state(self) -> dict[str, Any]:  # noqa: D102 (nn.Module state hook)
        return {
            "statistic": self.statistic,
            "context_steps": self.context_steps,
            "alarms": list(self.alarms),
            "seen": self.seen,
        }

    def set_extra_state(self, state: dict[str, Any]) -> None:  # noqa: D102
        self.statistic, self.context_steps = state["statistic"], state["context_steps"]
        self.alarms, self.seen = list(state["alarms"]), state["seen"]

    def continue_context(self, steps: int) -> None:
        """Count ``steps`` already taken in the current context (``run.init_from``).

        A run that starts from another run's checkpoint continues that run's context, as
        MBCD's own ``load`` does (it sets the count past ``min_steps``).
        """
        self.context_steps = steps

    def recalibrate(self) -> None:
        """Start a new context: the statistic and the context's step count restart."""
        self.statistic = 0.0
        self.context_steps = 0

    def update(self, llr: float, disagreement: float) -> bool:
        """Feed one transition's evidence; True if it raises a change.

        MBCD's order: the gate reads the step count before this transition is counted.
        """
        self.seen += 1
        if disagreement < self.max_std and self.context_steps > self.min_steps:
            self.statistic = max(0.0, self.statistic + llr)
        self.context_steps += 1
        if self.statistic > self.threshold:
            self.alarms.append(self.seen)
            self.recalibrate()
            return True
        return False

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        return self._write(tensordict_reset, False, self.statistic)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        flag = False
        llr = dis = math.nan
        if self.model is not None:
            obs = tensordict.get(keys.OBSERVATION).reshape(1, -1)
            act = tensordict.get(keys.ACTION).reshape(1, -1)
            nxt = next_tensordict.get(keys.OBSERVATION).reshape(1, -1)
            rew = next_tensordict.get(keys.REWARD).reshape(1, -1)
            llr_t, dis_t = mbcd_evidence(self.model, obs, act, nxt, rew.float(), self.num_stds)
            llr, dis = float(llr_t[0]), float(dis_t[0])
        if math.isfinite(llr):
            flag = self.update(llr, dis)
        else:  # no model yet (or no finite score): the step still counts in the context
            self.seen += 1
            self.context_steps += 1
        return self._write(next_tensordict, flag, self.statistic)
