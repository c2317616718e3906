"""Change detectors: TensorDict transforms on the real env's output.

A detector writes ``change`` (True on the step a change is detected) and
``change_score`` (its statistic) into every TensorDict the env emits. TorchRL has no
change detection; these are ours.

- :class:`OracleDetector` is the paper's own setting (Sec. IV-D): the agent is told when
  the dynamics change. It watches the ``("dynamics", <param>)`` entries that
  :class:`~fastslow.envs.DynamicsShift` writes and flags the step at which any of them
  takes a new value; the score is the largest relative change.

Every detector keeps its state per env: on a batched env (a TorchRL ``SerialEnv`` or
``ParallelEnv`` with the detector appended to the batch, ``batch_size [n]``) each of the
``n`` envs has its own statistic, calibration and alarms, and env ``i``'s flags are those
the detector would raise watching env ``i`` alone. The state is sized on the first batch
it sees; the scalar attributes (``statistic``, ``alarms``, ...) and :meth:`update` read
and drive env 0, the one env of an unbatched env.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import TYPE_CHECKING, Any, Generic, TypeVar

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.data.tensor_specs import Categorical
from torchrl.envs import Transform

from fastslow import keys

if TYPE_CHECKING:
    from fastslow.models import GaussianEnsemble

__all__ = ["DetectorTransform", "OracleDetector", "PerEnv"]

S = TypeVar("S")


def env_count(td: TensorDictBase) -> int:
    """How many envs a TensorDict holds: 1 for ``batch_size []``, else its numel."""
    return max(1, td.batch_size.numel())


def reset_mask(td: TensorDictBase | None, n: int) -> list[bool]:
    """Which of ``n`` envs a reset TensorDict resets (TorchRL's ``_reset``; all without)."""
    mask = None if td is None else td.get("_reset", None)
    return [True] * n if mask is None else [bool(m) for m in mask.reshape(n, -1).any(-1)]


class PerEnv(Generic[S]):
    """One state object per env, sized on the first batch a detector sees.

    Args:
        new: Makes a fresh state.
        fresh: Whether a state has seen nothing yet (so that it may be re-sized).

    Examples:
        >>> states = PerEnv(lambda: {"seen": 0}, fresh=lambda s: s["seen"] == 0)
        >>> states.resize(3)
        >>> len(states), states[0]
        (3, {'seen': 0})
    """

    def __init__(self, new: Callable[[], S], fresh: Callable[[S], bool]) -> None:
        self.new, self.fresh = new, fresh
        self.states: list[S] = [new()]

    def __len__(self) -> int:
        return len(self.states)

    def __getitem__(self, i: int) -> S:
        return self.states[i]

    def __iter__(self) -> Iterator[S]:
        return iter(self.states)

    def resize(self, n: int, owner: str = "detector") -> None:
        """Hold ``n`` states; only fresh states may be re-sized.

        Raises:
            ValueError: If the states have seen data of another number of envs.
        """
        if len(self.states) == n:
            return
        if not all(self.fresh(s) for s in self.states):
            raise ValueError(
                f"{owner}: it holds the state of {len(self.states)} env(s) and was given a "
                f"batch of {n}; use one detector per batched env"
            )
        self.states = [self.new() for _ in range(n)]

    def replace(self, states: Sequence[S]) -> None:
        """Take ``states`` as they are (a checkpoint's)."""
        self.states = list(states)


class DetectorTransform(Transform):
    """Base of the change detectors: writes ``change`` and ``change_score``, declares them.

    Subclasses call :meth:`_write` from their ``_reset`` and ``_step`` hooks. A learned
    detector reads the agent's dynamics model through :attr:`model`, which is kept out
    of the transform's module tree: the model is the learner's (it checkpoints it), so the
    env's state holds only the detector's own statistics and loads into a detector that
    is not armed yet (a resumed run arms it after loading).
    """

    @property
    def model(self) -> GaussianEnsemble | None:
        """The dynamics model the detector reads, or ``None`` (not armed)."""
        return self.__dict__.get("_watched_model")

    @model.setter
    def model(self, value: GaussianEnsemble | None) -> None:
        self.__dict__["_watched_model"] = value

    def __setattr__(self, name: str, value: Any) -> None:
        if name == "model":  # not nn.Module's: that would register it as a submodule
            self.__dict__["_watched_model"] = value
        else:
            super().__setattr__(name, value)

    def _write(
        self, td: TensorDictBase, flags: Sequence[bool], scores: Sequence[float]
    ) -> TensorDictBase:
        """Write each env's flag and score (``len(flags) == env_count(td)``)."""
        shape = (*td.batch_size, 1)
        flag = torch.tensor(list(flags), dtype=torch.bool, device=td.device).reshape(shape)
        score = torch.tensor(list(scores), dtype=torch.float32, device=td.device)
        td.set(self.out_keys[0], flag)
        td.set(self.out_keys[1], score.reshape(shape))
        return td

    def _transitions(
        self, tensordict: TensorDictBase, next_tensordict: TensorDictBase, n: int
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(obs, action, next_obs, reward)`` of the step, each ``[n, dim]``.

        On the device of the detector's model, where it has one (the env's TensorDicts
        stay on the CPU when ``run.device`` is a GPU; :mod:`fastslow.devices`).
        """
        parts = (
            tensordict.get(keys.OBSERVATION).reshape(n, -1),
            tensordict.get(keys.ACTION).reshape(n, -1),
            next_tensordict.get(keys.OBSERVATION).reshape(n, -1),
            next_tensordict.get(keys.REWARD).reshape(n, -1),
        )
        model = getattr(self, "model", None)
        if model is None:
            return parts
        device = model.in_mean.device
        obs, act, nxt, rew = (t.to(device) for t in parts)
        return obs, act, nxt, rew

    def watch_as(self, name: str) -> DetectorTransform:
        """Write under ``("watch", name, ...)``: a detector that only watches.

        The flag and score go to ``("watch", name, "change")`` and ``("watch", name,
        "change_score")`` instead of ``change`` and ``change_score``, beside the agent's
        own detector (:class:`~fastslow.switching.watch.DetectorWatch`).

        Returns:
            The detector itself.
        """
        self.out_keys = [(keys.WATCH, name, keys.CHANGE), (keys.WATCH, name, keys.CHANGE_SCORE)]
        return self

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        """Declare the flag (bool) and the score (float), shape ``[*batch, 1]``."""
        device, shape = observation_spec.device, (*observation_spec.shape, 1)
        change, score = self.out_keys[0], self.out_keys[1]
        observation_spec[change] = Categorical(2, shape=shape, dtype=torch.bool, device=device)
        observation_spec[score] = Unbounded(shape=shape, device=device)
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
        #: Per env: the parameter values at its last step (``None`` before its first).
        self.last: PerEnv[dict[str, float] | None] = PerEnv(lambda: None, lambda v: v is None)
        self._primed: list[dict[str, float] | None] = [None]
        self.changes = 0

    def prime(self, values: dict[str, float]) -> None:
        """Compare each env's first step with ``values``, the physics before it started.

        A run that starts from another run's checkpoint (``run.init_from``) at the step
        of a scheduled change starts under the new values; primed with the old ones, the
        oracle flags its first transition (one step after the change: that transition
        already ran under the new values).
        """
        self._primed = [dict(values)] * len(self.last)

    def get_extra_state(self) -> dict[str, Any]:  # noqa: D102 (nn.Module state hook)
        return {"last": list(self.last), "changes": self.changes}

    def set_extra_state(self, state: dict[str, Any]) -> None:  # noqa: D102
        last = state["last"]  # one env's dict (or None) in checkpoints before per-env state
        self.last.replace(last if isinstance(last, list) else [last])
        self.changes = state["changes"]

    def _values(self, td: TensorDictBase, n: int) -> list[dict[str, float]]:
        dyn = td.get(keys.DYNAMICS, None)
        if dyn is None:
            raise KeyError(
                "OracleDetector: the TensorDict has no 'dynamics' entry; put a "
                "DynamicsShift transform before it"
            )
        cols = {k: v.reshape(n, -1)[:, 0].tolist() for k, v in dyn.items()}
        return [{k: float(c[i]) for k, c in cols.items()} for i in range(n)]

    def _detect(
        self, td: TensorDictBase, primed: bool = False, mask: Sequence[bool] | None = None
    ) -> TensorDictBase:
        n = env_count(td)
        primes = self._primed if len(self._primed) == n else [self._primed[0]] * n
        self.last.resize(n, "OracleDetector")
        flags, scores = [], []
        for i, now in enumerate(self._values(td, n)):
            if mask is not None and not mask[i]:  # not reset: its entries are not its own
                flags.append(False)
                scores.append(0.0)
                continue
            last, self.last.states[i] = self.last[i], now
            if primed and primes[i] is not None:
                last, primes[i] = primes[i], None
            score = 0.0
            if last is not None:
                score = max(abs(now[k] - last[k]) / max(abs(last[k]), 1e-8) for k in now)
            changed = score > self.TOLERANCE
            self.changes += changed
            flags.append(changed)
            scores.append(score if changed else 0.0)
        self._primed = primes
        return self._write(td, flags, scores)

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        return self._detect(
            tensordict_reset, mask=reset_mask(tensordict, env_count(tensordict_reset))
        )

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        return self._detect(next_tensordict, primed=True)
