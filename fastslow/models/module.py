"""The ensemble as a TensorDict module with declared keys."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import NestedKey, TensorDictBase
from tensordict.nn import TensorDictModuleBase

from fastslow import keys
from fastslow.models.ensemble import GaussianEnsemble, Propagation
from fastslow.validation import check_tensor

__all__ = ["DynamicsModule"]


class DynamicsModule(TensorDictModuleBase):
    """Reads ``observation`` and ``action``; writes the predicted next observation and reward.

    A thin wrapper: the work is one call of :meth:`GaussianEnsemble.predict` on the
    flattened batch.

    Args:
        model: The ensemble.
        mode: Propagation mode (see :data:`~fastslow.models.ensemble.Propagation`); with
            ``fixed_member`` each row's member is read from ``"member"``.
        deterministic: Write Gaussian means instead of samples.
        out_keys: Where to write ``(next observation, reward)``; default
            ``[("next", "observation"), ("next", "reward")]``. TorchRL's
            ``ModelBasedEnvBase`` wants ``["observation", "reward"]``.

    Examples:
        >>> from tensordict import TensorDict
        >>> module = DynamicsModule(GaussianEnsemble(3, 1, members=2, elites=2))
        >>> td = module(TensorDict({"observation": torch.zeros(4, 3),
        ...                         "action": torch.zeros(4, 1)}, [4]))
        >>> td["next", "observation"].shape, td["next", "reward"].shape
        (torch.Size([4, 3]), torch.Size([4, 1]))
    """

    def __init__(
        self,
        model: GaussianEnsemble,
        *,
        mode: Propagation = "random_member",
        deterministic: bool = False,
        out_keys: Sequence[NestedKey] | None = None,
    ) -> None:
        super().__init__()
        self.model, self.mode, self.deterministic = model, mode, deterministic
        self.in_keys = [keys.OBSERVATION, keys.ACTION]
        self.out_keys = (
            list(out_keys)
            if out_keys is not None
            else [(keys.NEXT, keys.OBSERVATION), (keys.NEXT, keys.REWARD)]
        )

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Predict for every row of the TensorDict (any batch shape)."""
        m = self.model
        obs = check_tensor(
            "DynamicsModule",
            keys.OBSERVATION,
            tensordict.get(keys.OBSERVATION, None),
            last_dim=m.obs_dim,
        )
        act = check_tensor(
            "DynamicsModule", keys.ACTION, tensordict.get(keys.ACTION, None), last_dim=m.act_dim
        )
        if obs.shape[:-1] != act.shape[:-1]:
            raise ValueError(
                f"DynamicsModule: {keys.OBSERVATION!r} {tuple(obs.shape)} and "
                f"{keys.ACTION!r} {tuple(act.shape)} must share their leading dimensions"
            )
        batch = obs.shape[:-1]
        members = None
        if self.mode == "fixed_member":
            members = tensordict.get(keys.MEMBER, None)
            if members is None:
                raise KeyError(
                    f"DynamicsModule: mode='fixed_member' reads the member of each "
                    f"row from {keys.MEMBER!r}, which the TensorDict lacks"
                )
            members = members.reshape(-1)
        nxt, rew = m.predict(
            obs.reshape(-1, m.obs_dim).to(torch.float32),
            act.reshape(-1, m.act_dim).to(torch.float32),
            mode=self.mode,
            members=members,
            deterministic=self.deterministic,
        )
        tensordict.set(self.out_keys[0], nxt.reshape(*batch, m.obs_dim))
        tensordict.set(self.out_keys[1], rew.reshape(*batch, 1))
        return tensordict
