"""The fast/slow policy: route each step to the SAC actor or the planner."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from fastslow import keys
from fastslow.validation import check_tensor

__all__ = ["FastSlowPolicy"]


class FastSlowPolicy(TensorDictModuleBase):
    """Acts with ``fast`` or ``slow`` according to :attr:`mode`; writes which one acted.

    ``mode`` is ``"fast"`` or ``"slow"``; the agent loop sets it. Every TensorDict the
    policy fills gets ``"mode"`` (an index into :data:`fastslow.keys.MODES`), so the
    collected data show which system produced each action.

    Args:
        fast: The SAC actor (a TensorDict policy reading ``observation``).
        slow: The planner policy.
        mode: Initial mode.

    Examples:
        >>> from tensordict import TensorDict
        >>> from tensordict.nn import TensorDictModule
        >>> fast = TensorDictModule(lambda o: o[..., :1] * 0, ["observation"], ["action"])
        >>> slow = TensorDictModule(lambda o: o[..., :1] * 0 + 1, ["observation"], ["action"])
        >>> policy = FastSlowPolicy(fast, slow)
        >>> policy(TensorDict({"observation": torch.ones(3)}, []))["mode"].item()
        0
        >>> policy.mode = "slow"
        >>> policy(TensorDict({"observation": torch.ones(3)}, []))["action"].item()
        1.0
    """

    def __init__(
        self, fast: TensorDictModuleBase, slow: TensorDictModuleBase, mode: str = "fast"
    ) -> None:
        super().__init__()
        self.fast, self.slow = fast, slow
        self.in_keys = sorted({*fast.in_keys, *slow.in_keys}, key=str)
        self.out_keys = [keys.ACTION, keys.MODE]
        self.mode = mode

    @property
    def mode(self) -> str:
        """``"fast"`` or ``"slow"``."""
        return keys.MODES[self._mode]

    @mode.setter
    def mode(self, value: str) -> None:
        if value not in keys.MODES:
            raise ValueError(f"FastSlowPolicy.mode: expected one of {keys.MODES}, got {value!r}")
        self._mode = keys.MODES.index(value)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Act with the current system and record which one it was."""
        check_tensor("FastSlowPolicy", keys.OBSERVATION, tensordict.get(keys.OBSERVATION, None))
        system = self.fast if self._mode == 0 else self.slow
        tensordict = system(tensordict)
        tensordict.set(
            keys.MODE,
            torch.full(
                (*tensordict.batch_size, 1), self._mode, dtype=torch.int64, device=tensordict.device
            ),
        )
        return tensordict
