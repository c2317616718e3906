"""The model's per-transition evidence about a change, recorded for detector design.

Beyond the paper. A detector decides from evidence; which evidence separates a change of
dynamics from novel states is what the learned-detector issue asks. This module records
it, per real transition, with the agent's model, and sums it up per episode — so that
detectors can be designed and compared offline on the transitions of real runs
(``switching.watch: [evidence]``, :class:`~fastslow.switching.watch.DetectorWatch`):

* the **signed standardised residual** per dimension of ``x = (s' - s, r)``,
  ``r_d = (x_d - mu_d) / sigma_d`` with the elites' mean prediction ``mu`` and total
  variance ``sigma^2`` (aleatoric + epistemic). A change of gravity biases some
  dimensions (what Fig. 8 measures); novel states mostly widen the spread;
* the **novelty ratio** ``mean_d(var_epistemic / var_aleatoric)``: how much the elites
  disagree about the transition against the noise they predict (scale-free: above 1 the
  members disagree more than the noise, a state the model does not know).

Per episode (the ``watch/evidence/...`` metrics): the mean residual per dimension over
all scored transitions (``r<d>``) and over those with novelty below 1 (``rg<d>``, the
gated mean), the share that passed the gate (``gated``), the mean novelty ratio
(``novelty``) and the mean surprise ``log mean_d r_d^2`` (``surprise``, the statistic of
:class:`~fastslow.switching.EpisodeErrorDetector`). It never raises a change.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded

from fastslow import keys
from fastslow.models import GaussianEnsemble
from fastslow.switching.detectors import DetectorTransform, env_count
from fastslow.switching.learned import elite_moments

__all__ = ["EvidenceRecorder", "residual_evidence"]

#: A transition counts in the gated mean where the novelty ratio is below this.
GATE = 1.0


@torch.no_grad()
def residual_evidence(
    model: GaussianEnsemble,
    obs: torch.Tensor,
    action: torch.Tensor,
    next_obs: torch.Tensor,
    reward: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Signed standardised residuals ``[N, D]`` and novelty ratios ``[N]``.

    ``D`` is the observation's dimension plus one (the reward).

    Examples:
        >>> m = GaussianEnsemble(2, 1, members=3, elites=2, hidden_size=8)
        >>> r, nov = residual_evidence(m, torch.zeros(4, 2), torch.zeros(4, 1),
        ...                            torch.zeros(4, 2), torch.zeros(4, 1))
        >>> r.shape, nov.shape
        (torch.Size([4, 3]), torch.Size([4]))
    """
    pred, alea, epi = elite_moments(model, obs.float(), action.float())
    real = torch.cat([next_obs - obs, reward], -1).float()
    residual = (real - pred) / (alea + epi).clamp_min(1e-12).sqrt()
    novelty = (epi / alea.clamp_min(1e-12)).mean(-1)
    return residual, novelty


class EvidenceRecorder(DetectorTransform):
    """Writes each transition's residuals and novelty; never flags a change.

    Watch it (``switching.watch: [evidence]``): its per-episode summary is
    :meth:`summary`. Before it has a model it writes NaN.

    Examples:
        >>> from torchrl.envs import GymEnv, TransformedEnv
        >>> m = GaussianEnsemble(3, 1, members=3, elites=2, hidden_size=8)
        >>> env = TransformedEnv(GymEnv("Pendulum-v1"), EvidenceRecorder(m))
        >>> td = env.rollout(4)
        >>> td["next", "residual"].shape, bool(td["next", "change"].any())
        (torch.Size([4, 4]), False)
    """

    def __init__(self, model: GaussianEnsemble | None = None) -> None:
        super().__init__(
            in_keys=[keys.OBSERVATION, keys.ACTION], out_keys=[keys.CHANGE, keys.CHANGE_SCORE]
        )
        self.model = model
        self._base: tuple[str, ...] = ()

    def watch_as(self, name: str) -> DetectorTransform:  # noqa: D102 (the base's)
        super().watch_as(name)
        self._base = (keys.WATCH, name)
        return self

    def _key(self, leaf: str) -> Any:
        return (*self._base, leaf) if self._base else leaf

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        """Also declare ``residual`` ``[*batch, obs_dim + 1]`` and ``novelty``."""
        observation_spec = super().transform_observation_spec(observation_spec)
        batch, device = observation_spec.shape, observation_spec.device
        dim = observation_spec[keys.OBSERVATION].shape[-1] + 1
        observation_spec[self._key("residual")] = Unbounded(shape=(*batch, dim), device=device)
        observation_spec[self._key("novelty")] = Unbounded(shape=(*batch, 1), device=device)
        return observation_spec

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        n = env_count(tensordict_reset)
        self._write_evidence(tensordict_reset, None, None)
        return self._write(tensordict_reset, [False] * n, [0.0] * n)

    def _write_evidence(
        self, td: TensorDictBase, residual: torch.Tensor | None, novelty: torch.Tensor | None
    ) -> None:
        """Set ``residual`` and ``novelty`` (NaN where ``None``: nothing scored)."""
        obs = td.get(keys.OBSERVATION)
        # where the env's tensors live: a device-less env (make_env on the CPU) has no
        # td.device, and the model that scored them may be on run.device (a GPU)
        batch, device = td.batch_size, td.device if td.device is not None else obs.device
        dim = obs.shape[-1] + 1
        if residual is None or novelty is None:
            residual = torch.full((*batch, dim), math.nan)
            novelty = torch.full((*batch, 1), math.nan)
        td.set(self._key("residual"), residual.reshape(*batch, dim).to(device))
        td.set(self._key("novelty"), novelty.reshape(*batch, 1).to(device))

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        n = env_count(next_tensordict)
        residual = novelty = None
        if self.model is not None:
            obs, act, nxt, rew = self._transitions(tensordict, next_tensordict, n)
            residual, novelty = residual_evidence(self.model, obs, act, nxt, rew)
        self._write_evidence(next_tensordict, residual, novelty)
        return self._write(next_tensordict, [False] * n, [0.0] * n)

    def summary(self, batch: TensorDictBase, prefix: str) -> dict[str, float]:
        """The episode's evidence (module docstring), as ``<prefix>/<name>`` metrics."""
        res_key, nov_key = (keys.NEXT, *self._base, "residual"), (keys.NEXT, *self._base, "novelty")
        residual = batch[res_key]
        residual = residual.reshape(-1, residual.shape[-1])
        novelty = batch[nov_key].reshape(-1)
        scored = torch.isfinite(novelty) & torch.isfinite(residual).all(-1)
        if not scored.any():
            return {}
        r, nov = residual[scored].double(), novelty[scored].double()
        gated = nov < GATE
        out = {f"{prefix}/r{d}": float(v) for d, v in enumerate(r.mean(0))}
        if gated.any():
            out.update({f"{prefix}/rg{d}": float(v) for d, v in enumerate(r[gated].mean(0))})
        out[f"{prefix}/gated"] = float(gated.double().mean())
        out[f"{prefix}/novelty"] = float(nov.mean())
        out[f"{prefix}/surprise"] = float(torch.log((r**2).mean(-1) + 1e-12).mean())
        return out
