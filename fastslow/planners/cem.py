"""CEM and iCEM on plain tensors: maximise a batched objective over action sequences.

The optimizer knows nothing of models: it proposes candidate sequences ``[P, H, A]``
and an objective returns their values ``[P]``. That is why it is tested on known
objectives (a quadratic, a linear-quadratic system against LQR).

TorchRL's ``CEMPlanner`` restarts from mean 0 / std 1 at every call and has no warm
start, momentum, colored noise, kept elites or sampling prior; this one has all of
them, following iCEM (Pinneri et al. 2020, the paper's ref. [4]):

- **colored noise**: samples have power spectral density ``1/f**beta`` along time
  (``beta = 0`` is white noise, plain CEM; iCEM uses 2-4 for smoother sequences);
- **population decay**: iteration ``i`` samples ``max(population * decay**-i, 2 * elites)``;
- **kept elites**: a fraction of the elites is carried into the next iteration, and
  shifted by one step into the next planning step;
- **warm start**: the next planning step starts from this step's mean shifted by one;
- **reset** at episode start clears the warm start and kept elites (mbrl-lib #186);
- **momentum** on mean and std; samples are **clipped to the action bounds** (mbrl-lib
  #172); the result is the elites' mean or the best sample seen.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import torch
from torch import Tensor

from fastslow.devices import randn

__all__ = ["CEMOptimizer", "PlanResult", "colored_noise"]

Objective = Callable[[Tensor], Tensor]
#: Candidates ``[E, P, H, A]`` of a batch of envs -> values ``[E, P]``.
BatchObjective = Callable[[Tensor], Tensor]


def colored_noise(
    beta: float,
    shape: tuple[int, ...],
    horizon: int,
    *,
    generator: torch.Generator | None = None,
    device: torch.device | str = "cpu",
) -> Tensor:
    """Unit-variance Gaussian noise with power spectrum ``1/f**beta`` along the last axis.

    The spectral method of Timmer & König (1995), as in the iCEM paper: shape white
    complex noise in frequency space, invert, normalise by the exact std.

    Args:
        beta: Spectral exponent; 0 gives white noise.
        shape: Leading dimensions.
        horizon: Length of the time axis (last).
        generator: RNG.
        device: Device of the result.

    Returns:
        ``[*shape, horizon]`` float32 noise.

    Examples:
        >>> x = colored_noise(2.0, (4000,), 30, generator=torch.Generator().manual_seed(0))
        >>> round(float(x.std()), 1)
        1.0
    """
    if beta == 0 or horizon < 2:
        return randn(*shape, horizon, generator=generator, device=device)
    # Spectral noise is periodic: its first and last steps are strongly correlated,
    # which keeps a plan from ramping across the horizon. Draw twice the length, keep
    # the first half (still stationary, still unit variance).
    n = 2 * horizon
    f = torch.fft.rfftfreq(n, device=device)
    f[0] = 1.0 / n
    scale = f ** (-beta / 2.0)
    # Exact std of the result: DC and (even horizon) Nyquist bins count twice, the others
    # four times (colorednoise's formula leaves the DC bin out and overshoots unit variance).
    coef = torch.full_like(scale, 4.0)
    coef[0] = 2.0
    coef[-1] = 2.0  # n is even: the Nyquist bin
    sigma = torch.sqrt((coef * scale**2).sum()) / n
    re = randn(*shape, f.numel(), generator=generator, device=device) * scale
    im = randn(*shape, f.numel(), generator=generator, device=device) * scale
    im[..., -1] = 0.0
    re[..., -1] *= math.sqrt(2.0)
    im[..., 0] = 0.0
    re[..., 0] *= math.sqrt(2.0)
    return torch.fft.irfft(torch.complex(re, im), n=n)[..., :horizon] / sigma


@dataclass
class PlanResult:
    """One planning step's outcome.

    Attributes:
        actions: ``[H, A]`` the planned sequence (its first row is executed).
        value: Objective value of the returned sequence (mean of elites' values for
            ``result="mean"``, the best value for ``result="best"``).
        iterations: Iterations run.
        elite_std: Mean std of the final sampling distribution (how settled it is).
        evaluations: Candidate sequences evaluated.
    """

    actions: Tensor
    value: float
    iterations: int
    elite_std: float
    evaluations: int


class CEMOptimizer:
    """Cross-entropy method over action sequences, with the iCEM improvements.

    Args:
        horizon: Sequence length ``H``.
        low: ``[A]`` lower action bounds.
        high: ``[A]`` upper action bounds.
        population: Candidates per iteration (the first iteration's, with decay).
        elites: Candidates that refit the distribution.
        iterations: Iterations per planning step.
        momentum: ``alpha`` in ``new = alpha * old + (1 - alpha) * elite_stat``.
        init_std: Initial std as a fraction of the half range ``(high - low) / 2``.
        min_std: Floor on the std (same units as ``init_std``); 0 for none.
        noise_beta: Colored-noise exponent (0: plain CEM).
        population_decay: Factor by which the population shrinks per iteration (1: none).
        keep_elites: Fraction of elites kept into the next iteration and step (0: none).
        warm_start: Start each step from the previous mean shifted by one.
        result: ``mean`` (the final elites' mean) or ``best`` (the best sample seen).
        generator: RNG for sampling.

    Examples:
        >>> opt = CEMOptimizer(5, -torch.ones(2), torch.ones(2), population=200, elites=20,
        ...                    generator=torch.Generator().manual_seed(0))
        >>> target = torch.full((5, 2), 0.3)
        >>> plan = opt.optimize(lambda a: -((a - target) ** 2).sum((1, 2)))
        >>> bool((plan.actions - target).abs().max() < 0.05)
        True
    """

    def __init__(
        self,
        horizon: int,
        low: Tensor,
        high: Tensor,
        *,
        population: int = 400,
        elites: int = 64,
        iterations: int = 5,
        momentum: float = 0.1,
        init_std: float = 0.5,
        min_std: float = 0.0,
        noise_beta: float = 0.0,
        population_decay: float = 1.0,
        keep_elites: float = 0.0,
        warm_start: bool = True,
        result: Literal["mean", "best"] = "mean",
        generator: torch.Generator | None = None,
    ) -> None:
        if not 1 <= elites <= population:
            raise ValueError(
                f"CEMOptimizer: need 1 <= elites <= population, got elites={elites}"
                f", population={population}"
            )
        if not 0 <= momentum < 1 or not 0 <= keep_elites <= 1 or population_decay < 1:
            raise ValueError(
                "CEMOptimizer: need 0 <= momentum < 1, 0 <= keep_elites <= 1 and "
                "population_decay >= 1"
            )
        if result not in ("mean", "best"):
            raise ValueError(f"CEMOptimizer: result must be 'mean' or 'best', got {result!r}")
        self.horizon, self.low, self.high = horizon, low.float(), high.float()
        self.action_dim = low.numel()
        self.population, self.elites, self.iterations = population, elites, iterations
        self.momentum, self.noise_beta = momentum, noise_beta
        self.population_decay, self.keep_elites = population_decay, keep_elites
        self.warm_start, self.result = warm_start, result
        half = (self.high - self.low) / 2
        self.init_std = init_std * half
        self.min_std = min_std * half
        #: One RNG per env of a batch; env 0's is ``generator``, env ``i``'s is seeded
        #: ``generator.initial_seed() + ENV_SEED_STRIDE * i`` (see :meth:`_ensure_envs`).
        self.generators: list[torch.Generator | None] = [generator]
        self._mean: list[Tensor | None] = [None]
        self._kept: list[Tensor | None] = [None]

    #: Seed distance between the RNGs of consecutive envs of a batch.
    ENV_SEED_STRIDE = 7919

    @property
    def generator(self) -> torch.Generator | None:
        """Env 0's RNG (the only one when planning one env at a time)."""
        return self.generators[0]

    # ------------------------------------------------------------------------ state
    def _ensure_envs(self, n: int) -> None:
        """Per-env state (warm start, kept elites, RNG) for a batch of ``n`` envs."""
        while len(self.generators) < n:
            base = self.generators[0]
            gen = None
            if base is not None:
                seed = base.initial_seed() + self.ENV_SEED_STRIDE * len(self.generators)
                gen = torch.Generator(base.device).manual_seed(seed)
            self.generators.append(gen)
            self._mean.append(None)
            self._kept.append(None)

    def reset(self, envs: Tensor | None = None) -> None:
        """Forget the warm-start mean and kept elites (call at episode start).

        Args:
            envs: ``[E]`` bool, the envs of a batch that start an episode; ``None``: all.
        """
        for i in range(len(self._mean)):
            if envs is None or (i < envs.numel() and bool(envs[i])):
                self._mean[i] = None
                self._kept[i] = None

    def state_dict(self) -> dict[str, Any]:
        """The RNG states, warm-start means and kept elites, per env (for checkpoints)."""
        return {
            "generators": [None if g is None else g.get_state() for g in self.generators],
            "means": list(self._mean),
            "kept": list(self._kept),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` (also the single-env format of earlier versions)."""
        if "generator" in state:  # one env: {"generator", "mean", "kept"}
            state = {
                "generators": [state["generator"]],
                "means": [state["mean"]],
                "kept": [state["kept"]],
            }
        gens = state["generators"]
        self._ensure_envs(len(gens))
        for i, g in enumerate(gens):
            if g is None:
                continue
            if self.generators[i] is None:
                raise ValueError(
                    "CEMOptimizer.load_state_dict: the state has an RNG; this optimizer has none"
                )
            self.generators[i].set_state(g)  # type: ignore[union-attr]
        # onto this optimizer's device (checkpoints load on the CPU: fastslow.devices)
        here = [None if t is None else t.to(self.low.device) for t in state["means"]]
        kept = [None if t is None else t.to(self.low.device) for t in state["kept"]]
        self._mean = here + self._mean[len(gens) :]
        self._kept = kept + self._kept[len(gens) :]

    @property
    def warm_mean(self) -> Tensor | None:
        """The mean env 0's next step will start from (``None`` after a reset)."""
        return self._mean[0]

    @property
    def kept_elites(self) -> Tensor | None:
        """The elites carried into env 0's next step (``None`` after a reset)."""
        return self._kept[0]

    def _center(self) -> Tensor:
        return (self.low + self.high) / 2

    def _shift(self, seq: Tensor, fill: Tensor) -> Tensor:
        """Drop the first step, append ``fill`` ``[..., A]`` at the end."""
        return torch.cat([seq[..., 1:, :], fill.expand(*seq.shape[:-2], 1, self.action_dim)], -2)

    def _sample(self, n: int, mean: Tensor, std: Tensor, env: int = 0) -> Tensor:
        noise = colored_noise(
            self.noise_beta,
            (n, self.action_dim),
            self.horizon,
            generator=self.generators[env],
            device=mean.device,
        ).transpose(1, 2)
        return torch.clamp(mean + std * noise, self.low, self.high)

    # ------------------------------------------------------------------------- plan
    def optimize(
        self,
        objective: Objective,
        *,
        prior_mean: Tensor | None = None,
        prior_samples: Tensor | None = None,
    ) -> PlanResult:
        """Run one planning step for one env (env 0 of :meth:`optimize_batch`).

        Args:
            objective: Maps candidates ``[P, H, A]`` to values ``[P]`` (higher is better).
            prior_mean: ``[H, A]`` sampling mean to start from (e.g. the SAC policy's
                sequence); overrides the warm start, and is itself a first-iteration
                candidate.
            prior_samples: ``[K, H, A]`` extra candidates for the first iteration (e.g.
                samples of the SAC policy).

        Returns:
            The plan; the optimizer keeps its warm start and kept elites for the next
            call.
        """
        h, a = self.horizon, self.action_dim
        if prior_mean is not None and prior_mean.shape != (h, a):
            raise ValueError(
                f"CEMOptimizer.optimize: prior_mean must be [{h}, {a}], got "
                f"{tuple(prior_mean.shape)}"
            )
        return self.optimize_batch(
            lambda c: objective(c[0]).reshape(1, -1),
            1,
            prior_mean=None if prior_mean is None else prior_mean[None],
            prior_samples=None if prior_samples is None else prior_samples[None],
        )[0]

    def optimize_batch(
        self,
        objective: BatchObjective,
        envs: int,
        *,
        prior_mean: Tensor | None = None,
        prior_samples: Tensor | None = None,
    ) -> list[PlanResult]:
        """Run one planning step for each of ``envs`` envs in one batched optimization.

        Each env keeps its own warm start, kept elites and RNG, so env ``i`` plans
        exactly as it would alone with its RNG (given an objective that scores each
        env's candidates independently). Envs whose kept elites were reset get padding
        candidates that can never be elites, so every env's candidate set is its own.

        Args:
            objective: Maps candidates ``[E, P, H, A]`` to values ``[E, P]``.
            envs: ``E``.
            prior_mean: ``[E, H, A]`` sampling means to start from (see :meth:`optimize`).
            prior_samples: ``[E, K, H, A]`` extra first-iteration candidates.

        Returns:
            One plan per env.
        """
        h, a, e = self.horizon, self.action_dim, envs
        self._ensure_envs(e)
        if prior_mean is not None:
            if prior_mean.shape != (e, h, a):
                raise ValueError(
                    f"CEMOptimizer.optimize_batch: prior_mean must be [{e}, {h}, {a}], got "
                    f"{tuple(prior_mean.shape)}"
                )
            mean = torch.clamp(prior_mean.float(), self.low, self.high)
        else:
            center = self._center().expand(h, a)
            mean = torch.stack(
                [m if self.warm_start and m is not None else center.clone() for m in self._mean[:e]]
            )
        std = self.init_std.expand(e, h, a).clone()
        dev = mean.device
        kept_list = self._kept[:e]
        n_kept = max((k.shape[0] for k in kept_list if k is not None), default=0)
        kept: Tensor | None = None
        pad = torch.zeros(e, dtype=torch.long, device=dev)
        if n_kept:
            fill = torch.zeros(n_kept, h, a, device=dev)
            kept = torch.stack([k if k is not None else fill for k in kept_list])
            pad = torch.tensor([0 if k is not None else n_kept for k in kept_list], device=dev)
        best_value = torch.full((e,), -math.inf, device=dev)
        best_seq = mean.clone()
        evaluations = [0] * e
        elite_values = torch.zeros(e, 0)
        for i in range(self.iterations):
            n = max(int(self.population * self.population_decay ** (-i)), 2 * self.elites)
            cands = torch.stack([self._sample(n, mean[j], std[j], j) for j in range(e)])
            first = [prior_samples, mean[:, None] if prior_mean is not None else None]
            extra = [c for c in (kept, *(first if i == 0 else ())) if c is not None]
            if extra:
                cands = torch.cat([cands, *(torch.clamp(x, self.low, self.high) for x in extra)], 1)
            if i == self.iterations - 1:
                cands = torch.cat([cands, mean[:, None]], 1)  # iCEM: the mean is a candidate
            values = objective(cands).reshape(e, -1).float()
            if values.shape[1] != cands.shape[1]:
                raise ValueError(
                    f"CEMOptimizer: the objective returned {values.shape[1]} "
                    f"values for {cands.shape[1]} candidates"
                )
            values = torch.nan_to_num(values, nan=-math.inf)
            real = torch.full((e,), cands.shape[1], device=dev) - (pad if kept is not None else 0)
            if kept is not None and bool(pad.any()):
                # padding (kept elites an env does not have) can never be an elite: it
                # sits in the kept slot, so move it to the end and mask it out
                order = torch.arange(cands.shape[1], device=dev)
                perms = []
                for j in range(e):
                    if pad[j]:
                        slot = (order >= n) & (order < n + n_kept)
                        perms.append(torch.cat([order[~slot], order[slot]]))
                    else:
                        perms.append(order)
                perm = torch.stack(perms)
                cands = torch.gather(cands, 1, perm[:, :, None, None].expand_as(cands))
                values = torch.gather(values, 1, perm)
                values[torch.arange(cands.shape[1], device=dev)[None] >= real[:, None]] = -math.inf
            for j in range(e):
                evaluations[j] += int(real[j])
            k = min(self.elites, int(real.min()))
            elite_values, idx = values.topk(k, dim=1)
            elite = torch.gather(cands, 1, idx[:, :, None, None].expand(e, k, h, a))
            better = elite_values[:, 0] > best_value
            best_value = torch.where(better, elite_values[:, 0], best_value)
            best_seq = torch.where(better[:, None, None], elite[:, 0], best_seq)
            new_mean, new_std = elite.mean(1), elite.std(1, unbiased=False)
            mean = self.momentum * mean + (1 - self.momentum) * new_mean
            std = torch.maximum(self.momentum * std + (1 - self.momentum) * new_std, self.min_std)
            n_keep = round(self.keep_elites * k)
            kept = elite[:, :n_keep] if n_keep else None
            pad = torch.zeros(e, dtype=torch.long, device=dev)
            n_kept = n_keep
        plan = best_seq if self.result == "best" else mean
        fill = self._center()
        results = []
        for j in range(e):
            value = float(best_value[j]) if self.result == "best" else float(elite_values[j].mean())
            # Warm start for the next step: shift by one, refill the last step.
            self._mean[j] = self._shift(mean[j], fill)
            self._kept[j] = None if kept is None else self._shift(kept[j], fill)
            results.append(
                PlanResult(
                    actions=plan[j].clone(),
                    value=value,
                    iterations=self.iterations,
                    elite_std=float(std[j].mean()),
                    evaluations=evaluations[j],
                )
            )
        return results
