"""The planner as a TensorDict policy that runs inside a TorchRL collector."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from fastslow import keys
from fastslow.planners.cem import CEMOptimizer
from fastslow.planners.objective import ModelReturn
from fastslow.planners.priors import PolicyPrior, ZeroPrior
from fastslow.validation import check_tensor

__all__ = ["PlannerPolicy"]


class PlannerPolicy(TensorDictModuleBase):
    """Reads ``observation`` (and ``is_init``); writes ``action`` and planning diagnostics.

    On ``is_init`` (the first step of an episode) that env's warm start and kept elites
    are reset. Writes ``("planner", "return")`` (the planned return on the model),
    ``("planner", "iterations")`` and ``("planner", "elite_std")``. A batch of
    environments (a TorchRL ``SerialEnv``/``ParallelEnv``, or several evaluation
    episodes at once) is planned in one batched optimization: one model rollout for all
    envs' candidates, while each env keeps its own warm start, kept elites and sampling
    RNG (:meth:`CEMOptimizer.optimize_batch
    <fastslow.planners.CEMOptimizer.optimize_batch>`), so that with the model's mean
    propagation each env plans exactly as it would alone. Draws that are not the
    optimizer's are taken for the whole batch at once: the model's sampling noise, and
    the stochastic SAC samples of ``planner.prior_samples`` (global RNG).

    Args:
        optimizer: The CEM/iCEM optimizer.
        objective: The model return.
        prior: Where the sampling mean starts (:class:`ZeroPrior` or :class:`PolicyPrior`).

    Examples:
        >>> from tensordict import TensorDict
        >>> from fastslow.models import GaussianEnsemble
        >>> model = GaussianEnsemble(3, 1, members=2, elites=2, hidden_size=16)
        >>> policy = PlannerPolicy(CEMOptimizer(5, -torch.ones(1), torch.ones(1),
        ...                                     population=32, elites=4, iterations=2),
        ...                        ModelReturn(model))
        >>> td = policy(TensorDict({"observation": torch.zeros(3),
        ...                         "is_init": torch.ones(1, dtype=torch.bool)}, []))
        >>> td["action"].shape, td["planner", "return"].shape
        (torch.Size([1]), torch.Size([1]))
    """

    RETURN = (keys.PLANNER, "return")
    ITERATIONS = (keys.PLANNER, "iterations")
    ELITE_STD = (keys.PLANNER, "elite_std")

    def __init__(
        self,
        optimizer: CEMOptimizer,
        objective: ModelReturn,
        prior: ZeroPrior | PolicyPrior | None = None,
    ) -> None:
        super().__init__()
        self.optimizer, self.objective = optimizer, objective
        self.prior = prior if prior is not None else ZeroPrior()
        self.in_keys = [keys.OBSERVATION, keys.IS_INIT]
        self.out_keys = [keys.ACTION, self.RETURN, self.ITERATIONS, self.ELITE_STD]

    def reset(self) -> None:
        """Forget the warm start (a new episode)."""
        self.optimizer.reset()

    def plan_one(self, obs: torch.Tensor, is_init: bool) -> tuple[torch.Tensor, list[float]]:
        """Plan from one observation; returns the action and the diagnostics."""
        actions, diags = self.plan(obs[None], torch.tensor([is_init]))
        return actions[0], diags[0].tolist()

    def plan(self, obs: torch.Tensor, is_init: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Plan for a batch of envs at once.

        Args:
            obs: ``[E, obs_dim]`` observations.
            is_init: ``[E]`` bool: which envs start an episode (their state is reset).

        Returns:
            ``(actions [E, A], diagnostics [E, 3])`` (planned return, iterations, std).
        """
        if bool(is_init.any()):
            self.optimizer.reset(is_init.reshape(-1).cpu())
        e = obs.shape[0]
        prior = self.prior(obs)
        plans = self.optimizer.optimize_batch(
            lambda a: self.objective(obs, a),
            e,
            prior_mean=prior,
            prior_samples=self.prior.samples(obs),
        )
        actions = torch.stack([p.actions[0] for p in plans])
        diags = torch.tensor(
            [[p.value, float(p.iterations), p.elite_std] for p in plans], dtype=torch.float32
        )
        return actions, diags

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Plan an action for every row of the TensorDict (all rows at once)."""
        obs = check_tensor(
            "PlannerPolicy",
            keys.OBSERVATION,
            tensordict.get(keys.OBSERVATION, None),
            last_dim=self.objective.model.obs_dim,
        )
        init = tensordict.get(keys.IS_INIT, None)
        batch = obs.shape[:-1]
        flat_obs = obs.reshape(-1, obs.shape[-1])
        if flat_obs.shape[0] > 1 and init is None:
            raise ValueError("PlannerPolicy: a batch of envs needs 'is_init' to reset per env")
        flat_init = (
            torch.ones(flat_obs.shape[0], dtype=torch.bool)
            if init is None
            else init.reshape(-1).cpu()
        )
        action, diag = self.plan(flat_obs, flat_init)
        action = action.reshape(*batch, -1).to(obs.device)
        diag = diag.reshape(*batch, 3).to(obs.device)
        tensordict.set(keys.ACTION, action)
        for j, key in enumerate((self.RETURN, self.ITERATIONS, self.ELITE_STD)):
            tensordict.set(key, diag[..., j : j + 1])
        return tensordict
