"""The learned model as a TorchRL environment."""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs.model_based import ModelBasedEnvBase

from fastslow import keys
from fastslow.models.ensemble import GaussianEnsemble, Propagation
from fastslow.models.module import DynamicsModule

__all__ = ["ModelEnv"]


class ModelEnv(ModelBasedEnvBase):
    """A batch-unlocked TorchRL env that steps by sampling the ensemble.

    Reset takes the start states from the reset TensorDict's ``observation`` when it
    has one; otherwise it samples them from ``start_states`` (e.g. observations of
    ``D_real``). The model never ends an episode by itself (``done`` is always False, as
    in HalfCheetah); wrap the env with a ``StepCounter`` to cut rollouts. This is the
    TorchRL-native door to the model (``env.rollout``, TorchRL's ``CEMPlanner``); the
    library's own hot loops call :meth:`GaussianEnsemble.predict` directly.

    Args:
        model: The ensemble.
        action_low: Lower action bounds, ``[act_dim]``.
        action_high: Upper action bounds, ``[act_dim]``.
        start_states: ``[N, obs_dim]`` pool of start observations for reset.
        mode: Propagation mode; ``fixed_member`` draws each particle's member at reset
            and carries it as ``"member"``.
        deterministic: Step with the Gaussian means.

    Examples:
        >>> model = GaussianEnsemble(3, 1, members=2, elites=2)
        >>> env = ModelEnv(model, -torch.ones(1), torch.ones(1), start_states=torch.zeros(10, 3))
        >>> td = env.rollout(4, auto_reset=True, tensordict=TensorDict({}, [6]))
        >>> td.shape, td["next", "observation"].shape
        (torch.Size([6, 4]), torch.Size([6, 4, 3]))
    """

    def __init__(
        self,
        model: GaussianEnsemble,
        action_low: Tensor,
        action_high: Tensor,
        *,
        start_states: Tensor | None = None,
        mode: Propagation = "random_member",
        deterministic: bool = False,
    ) -> None:
        device = model.in_mean.device
        out_keys = [keys.OBSERVATION, keys.REWARD]
        super().__init__(
            DynamicsModule(model, mode=mode, deterministic=deterministic, out_keys=out_keys),
            device=device,
        )
        self.model, self.mode = model, mode
        obs = {keys.OBSERVATION: Unbounded(shape=(model.obs_dim,), device=device)}
        if mode == "fixed_member":
            obs[keys.MEMBER] = Unbounded(shape=(), dtype=torch.int64, device=device)
        self.observation_spec = Composite(obs, device=device)
        self.action_spec = Bounded(
            low=action_low.to(device),
            high=action_high.to(device),
            shape=(model.act_dim,),
            device=device,
        )
        self.reward_spec = Unbounded(shape=(1,), device=device)
        self.start_states = None if start_states is None else start_states.to(device)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        batch = tensordict.batch_size if tensordict is not None else self.batch_size
        obs = None if tensordict is None else tensordict.get(keys.OBSERVATION, None)
        n = int(torch.Size(batch).numel())
        if obs is None:
            if self.start_states is None:
                raise ValueError(
                    "ModelEnv.reset: pass start observations in the reset "
                    "TensorDict or give the env start_states"
                )
            idx = torch.randint(self.start_states.shape[0], (n,), device=self.device)
            obs = self.start_states[idx].reshape(*batch, self.model.obs_dim)
        out = TensorDict(
            {
                keys.OBSERVATION: obs.clone(),
                keys.DONE: torch.zeros(*batch, 1, dtype=torch.bool, device=self.device),
                keys.TERMINATED: torch.zeros(*batch, 1, dtype=torch.bool, device=self.device),
            },
            batch_size=batch,
            device=self.device,
        )
        if self.mode == "fixed_member":
            out.set(keys.MEMBER, self.model.assign_members(n).reshape(batch))
        return out

    def _set_seed(self, seed: int | None) -> None:
        if seed is not None:
            torch.manual_seed(seed)
