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

    On ``is_init`` (the first step of an episode) the optimizer's warm start and kept
    elites are reset. Writes ``("planner", "return")`` (the planned return on the
    model), ``("planner", "iterations")`` and ``("planner", "elite_std")``. A batch of
    environments is planned one at a time.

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
        if is_init:
            self.optimizer.reset()
        plan = self.optimizer.optimize(
            lambda a: self.objective(obs, a),
            prior_mean=self.prior(obs),
            prior_samples=self.prior.samples(obs),
        )
        return plan.actions[0], [plan.value, float(plan.iterations), plan.elite_std]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Plan an action for every row of the TensorDict."""
        obs = check_tensor(
            "PlannerPolicy",
            keys.OBSERVATION,
            tensordict.get(keys.OBSERVATION, None),
            last_dim=self.objective.model.obs_dim,
        )
        init = tensordict.get(keys.IS_INIT, None)
        batch = obs.shape[:-1]
        flat_obs = obs.reshape(-1, obs.shape[-1])
        flat_init = (
            torch.ones(flat_obs.shape[0], dtype=torch.bool)
            if init is None
            else init.reshape(-1).cpu()
        )
        if flat_obs.shape[0] > 1 and init is None:
            raise ValueError("PlannerPolicy: a batch of envs needs 'is_init' to reset per env")
        actions, diags = [], []
        for i in range(flat_obs.shape[0]):
            a, d = self.plan_one(flat_obs[i], bool(flat_init[i]))
            actions.append(a)
            diags.append(d)
        action = torch.stack(actions).reshape(*batch, -1).to(obs.device)
        diag = torch.tensor(diags, dtype=torch.float32, device=obs.device).reshape(*batch, 3)
        tensordict.set(keys.ACTION, action)
        for j, key in enumerate((self.RETURN, self.ITERATIONS, self.ELITE_STD)):
            tensordict.set(key, diag[..., j : j + 1])
        return tensordict
