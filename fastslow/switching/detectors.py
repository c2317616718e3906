"""Change detectors: TensorDict transforms on the real env's output.

A detector writes ``change`` (True on the step a change is detected) and
``change_score`` (its statistic) into every TensorDict the env emits. TorchRL has no
change detection; these are ours.

- :class:`OracleDetector` is the paper's own setting (Sec. IV-D): the agent is told when
  the dynamics change. It watches the ``("dynamics", <param>)`` entries that
  :class:`~fastslow.envs.DynamicsShift` writes and flags the step at which any of them
  takes a new value; the score is the largest relative change.
"""

from __future__ import annotations

from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.data.tensor_specs import Categorical
from torchrl.envs import Transform

from fastslow import keys

__all__ = ["DetectorTransform", "OracleDetector"]


class DetectorTransform(Transform):
    """Base of the change detectors: writes ``change`` and ``change_score``, declares them.

    Subclasses call :meth:`_write` from their ``_reset`` and ``_step`` hooks. A learned
    detector reads the agent's dynamics model through :attr:`model`, which is kept out
    of the transform's module tree: the model is the learner's (it checkpoints it), so the
    env's state holds only the detector's own statistics and loads into a detector that
    is not armed yet (a resumed run arms it after loading).
    """

    @property
    def model(self) -> Any:
        """The dynamics model the detector reads, or ``None`` (not armed)."""
        return self.__dict__.get("_watched_model")

    @model.setter
    def model(self, value: Any) -> None:
        self.__dict__["_watched_model"] = value

    def __setattr__(self, name: str, value: Any) -> None:
        if name == "model":  # not nn.Module's: that would register it as a submodule
            self.__dict__["_watched_model"] = value
        else:
            super().__setattr__(name, value)

    def _write(self, td: TensorDictBase, flag: bool, score: float) -> TensorDictBase:
        td.set(
            keys.CHANGE, torch.full((*td.batch_size, 1), flag, dtype=torch.bool, device=td.device)
        )
        td.set(
            keys.CHANGE_SCORE,
            torch.full((*td.batch_size, 1), score, dtype=torch.float32, device=td.device),
        )
        return td

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        """Declare ``change`` (bool) and ``change_score`` (float), shape ``[1]``."""
        device = observation_spec.device
        observation_spec[keys.CHANGE] = Categorical(2, shape=(1,), dtype=torch.bool, device=device)
        observation_spec[keys.CHANGE_SCORE] = Unbounded(shape=(1,), device=device)
        return observation_spec

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:  # noqa: D102
        return tensordict


class OracleDetector(DetectorTransform):
    """Flags the step at which the scheduled physical parameters change.

    Place it after :class:`~fastslow.envs.DynamicsShift` in a ``TransformedEnv``.

    Examples:
        >>> from torchrl.envs import GymEnv, TransformedEnv, Compose
        >>> from fastslow.envs import DynamicsShift, Shift
        >>> env = TransformedEnv(GymEnv("Pendulum-v1"), Compose(
        ...     DynamicsShift([Shift(3, {"gravity": 5.0})]), OracleDetector()))
        >>> td = env.rollout(5)
        >>> td["next", "change"].squeeze(-1).tolist()
        [False, False, True, False, False]
    """

    #: Relative changes up to this are rounding, not a change: primed values are Python
    #: floats, the env reports float32 (9.81 and float32(9.81) differ by 4e-8).
    TOLERANCE = 1e-6

    def __init__(self) -> None:
        super().__init__(in_keys=[keys.DYNAMICS], out_keys=[keys.CHANGE, keys.CHANGE_SCORE])
        self._last: dict[str, float] | None = None
        self._primed: dict[str, float] | None = None
        self.changes = 0

    def prime(self, values: dict[str, float]) -> None:
        """Compare the first step with ``values``, the physics before this env started.

        A run that starts from another run's checkpoint (``run.init_from``) at the step
        of a scheduled change starts under the new values; primed with the old ones, the
        oracle flags its first transition (one step after the change: that transition
        already ran under the new values).
        """
        self._primed = dict(values)

    def get_extra_state(self) -> dict[str, Any]:  # noqa: D102 (nn.Module state hook)
        return {"last": self._last, "changes": self.changes}

    def set_extra_state(self, state: dict[str, Any]) -> None:  # noqa: D102
        self._last, self.changes = state["last"], state["changes"]

    def _values(self, td: TensorDictBase) -> dict[str, float]:
        dyn = td.get(keys.DYNAMICS, None)
        if dyn is None:
            raise KeyError(
                "OracleDetector: the TensorDict has no 'dynamics' entry; put a "
                "DynamicsShift transform before it"
            )
        return {k: float(v.reshape(-1)[0]) for k, v in dyn.items()}

    def _detect(self, td: TensorDictBase, primed: bool = False) -> TensorDictBase:
        now = self._values(td)
        last, self._last = self._last, now
        if primed and self._primed is not None:
            last, self._primed = self._primed, None
        if last is None:
            return self._write(td, False, 0.0)
        score = max(abs(now[k] - last[k]) / max(abs(last[k]), 1e-8) for k in now)
        changed = score > self.TOLERANCE
        if changed:
            self.changes += 1
        return self._write(td, changed, score if changed else 0.0)

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        return self._detect(tensordict_reset)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        return self._detect(next_tensordict, primed=True)
