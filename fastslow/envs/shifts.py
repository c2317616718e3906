"""Dynamics shifts: change an environment's physics on a schedule of global steps.

The paper's experiments change HalfCheetah's gravity from 9.81 m/s^2 to another value
and watch how each agent adapts (Sec. IV-B). :class:`DynamicsShift` is a TorchRL
transform that does this for any gymnasium MuJoCo env (and for classic-control envs
with a gravity attribute, such as ``Pendulum-v1``): it counts real steps across episode
resets and, when the count reaches a scheduled step, writes the new values into the
simulator in place. It also writes the values in force into every TensorDict it emits,
under ``("dynamics", <param>)``, so they can be logged and plotted.

TorchRL has no such transform; this one is ours.

A parameter is a small adapter (:class:`DynamicsParameter`) that reads and writes one
physical quantity of the unwrapped gymnasium env. Gravity, body mass scale and friction
scale ship here; a further parameter is one more subclass added to :data:`PARAMETERS`.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import gymnasium as gym
import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs import Transform

from fastslow import keys

if TYPE_CHECKING:
    import mujoco

__all__ = [
    "PARAMETERS",
    "BodyMassScale",
    "DynamicsParameter",
    "DynamicsShift",
    "FrictionScale",
    "Gravity",
    "Shift",
]


def _mujoco_model(env: gym.Env) -> mujoco.MjModel | None:
    model = getattr(env, "model", None)
    if model is None:
        return None
    try:
        import mujoco
    except ImportError:  # pragma: no cover - mujoco is a dependency
        return None
    return model if isinstance(model, mujoco.MjModel) else None


class DynamicsParameter:
    """One physical quantity of a gymnasium env that a shift may change.

    Subclasses set :attr:`name` and implement :meth:`read` and :meth:`write` on the
    *unwrapped* gymnasium env. :meth:`bind` is called once, before any write, so that a
    parameter can remember nominal values (a scale is relative to them).
    """

    name: ClassVar[str]

    def bind(self, env: gym.Env) -> None:
        """Remember what :meth:`write` needs (e.g. nominal values). Default: nothing."""

    def read(self, env: gym.Env) -> float:
        """The parameter's current value."""
        raise NotImplementedError

    def write(self, env: gym.Env, value: float) -> None:
        """Set the parameter in place; takes effect from the next simulator step."""
        raise NotImplementedError


class Gravity(DynamicsParameter):
    """Gravity magnitude in m/s^2 (positive; MuJoCo's default is 9.81 pointing down).

    Works on MuJoCo envs (``model.opt.gravity``) and on classic-control envs that keep
    gravity in an attribute (``g`` in Pendulum, ``gravity`` in CartPole/MountainCar).
    """

    name = "gravity"

    def _attr(self, env: gym.Env) -> str:
        for attr in ("g", "gravity"):
            if isinstance(getattr(env, attr, None), (int, float)):
                return attr
        raise TypeError(
            f"Gravity: {type(env).__name__} is neither a MuJoCo env (unwrapped.model) nor "
            "has a numeric 'g'/'gravity' attribute"
        )

    def read(self, env: gym.Env) -> float:  # noqa: D102
        model = _mujoco_model(env)
        if model is not None:
            return float(-model.opt.gravity[2])
        return float(getattr(env, self._attr(env)))

    def write(self, env: gym.Env, value: float) -> None:  # noqa: D102
        model = _mujoco_model(env)
        if model is not None:
            model.opt.gravity[2] = -float(value)
        else:
            setattr(env, self._attr(env), float(value))


class _MujocoScale(DynamicsParameter):
    """A factor on nominal MuJoCo model arrays, remembered at bind time."""

    def __init__(self) -> None:
        self._nominal: dict[str, np.ndarray] = {}
        self._scale = 1.0

    def _arrays(self, model: mujoco.MjModel) -> dict[str, np.ndarray]:
        raise NotImplementedError

    def _model(self, env: gym.Env) -> mujoco.MjModel:
        model = _mujoco_model(env)
        if model is None:
            raise TypeError(f"{type(self).__name__}: {type(env).__name__} is not a MuJoCo env")
        return model

    def bind(self, env: gym.Env) -> None:
        if not self._nominal:
            self._nominal = {k: v.copy() for k, v in self._arrays(self._model(env)).items()}

    def read(self, env: gym.Env) -> float:
        return self._scale

    def write(self, env: gym.Env, value: float) -> None:
        self.bind(env)
        for name, array in self._arrays(self._model(env)).items():
            array[...] = self._nominal[name] * float(value)
        self._scale = float(value)


class BodyMassScale(_MujocoScale):
    """Factor on every body's nominal mass and rotational inertia (a density scale)."""

    name = "body_mass_scale"

    def _arrays(self, model: mujoco.MjModel) -> dict[str, np.ndarray]:
        return {"body_mass": model.body_mass, "body_inertia": model.body_inertia}


class FrictionScale(_MujocoScale):
    """Factor on every geom's nominal sliding friction coefficient."""

    name = "friction_scale"

    def _arrays(self, model: mujoco.MjModel) -> dict[str, np.ndarray]:
        return {"geom_friction": model.geom_friction[:, :1]}

    def write(self, env: gym.Env, value: float) -> None:  # noqa: D102
        # geom_friction[:, :1] is a view; write through the full array.
        self.bind(env)
        model = self._model(env)
        model.geom_friction[:, 0] = self._nominal["geom_friction"][:, 0] * float(value)
        self._scale = float(value)


#: Parameter name -> class; extend with a further :class:`DynamicsParameter` subclass.
PARAMETERS: dict[str, type[DynamicsParameter]] = {
    cls.name: cls for cls in (Gravity, BodyMassScale, FrictionScale)
}


@dataclass(frozen=True)
class Shift:
    """New parameter values that hold from global real step ``at_step`` on.

    Examples:
        >>> Shift(5_000, {"gravity": 15.0})
        Shift(at_step=5000, values={'gravity': 15.0})
    """

    at_step: int
    values: Mapping[str, float]


class DynamicsShift(Transform):
    """Changes physical parameters of a gymnasium MuJoCo env on a step schedule.

    The transform counts real environment steps over the life of the env (episode
    resets do not reset the count). Shift ``k`` with ``at_step = N`` takes effect once
    ``N`` steps have been taken: transitions ``0 … N-1`` run under the old values and
    transition ``N`` on under the new ones. The values in force for the *coming*
    transition are written under ``("dynamics", <param>)`` (shape ``[1]``, float32) on
    reset and into ``next`` on each step, so after TorchRL's ``step_mdp`` the root of
    step ``t`` carries the values that govern transition ``t``.

    Without a schedule the transform only reports the values, and :meth:`set_values`
    changes them by hand; an evaluation env uses that to mirror the training env.

    Args:
        schedule: Shifts in strictly increasing ``at_step`` order.
        params: Parameter names to track and write; defaults to those in the schedule
            plus ``"gravity"``.

    Examples:
        >>> from torchrl.envs import GymEnv, TransformedEnv
        >>> env = TransformedEnv(GymEnv("HalfCheetah-v5"),
        ...                      DynamicsShift([Shift(3, {"gravity": 15.0})]))
        >>> td = env.rollout(5)
        >>> td["dynamics", "gravity"].squeeze(-1).tolist()
        [9.8100004196167, 9.8100004196167, 9.8100004196167, 15.0, 15.0]
        >>> env.transform.global_step
        5
    """

    def __init__(self, schedule: Sequence[Shift] = (), params: Sequence[str] | None = None) -> None:
        super().__init__(in_keys=[], out_keys=[])
        schedule = sorted(schedule, key=lambda s: s.at_step)
        steps = [s.at_step for s in schedule]
        if len(set(steps)) != len(steps) or any(s < 0 for s in steps):
            raise ValueError(
                f"DynamicsShift: at_step values must be distinct and >= 0, got {steps}"
            )
        names = list(params) if params is not None else ["gravity"]
        for shift in schedule:
            names += [n for n in shift.values if n not in names]
        unknown = [n for n in names if n not in PARAMETERS]
        if unknown:
            raise ValueError(
                f"DynamicsShift: unknown parameter(s) {unknown}; known: {sorted(PARAMETERS)}"
            )
        self.schedule: tuple[Shift, ...] = tuple(schedule)
        self.params = {n: PARAMETERS[n]() for n in names}
        self.out_keys = [keys.dynamics(n) for n in names]
        self._boundaries = frozenset(steps)
        self._nominal: dict[str, float] | None = None
        self._manual: dict[str, float] = {}
        self._reset_rng: dict[str, Any] | None = None
        self.register_buffer("_global_step", torch.zeros((), dtype=torch.int64))

    # ----------------------------------------------------------------- simulator access
    def _gym_env(self) -> gym.Env:
        parent = self.parent
        if parent is None:
            raise RuntimeError("DynamicsShift must sit in a TransformedEnv before it is used")
        base = parent.base_env
        gym_env = getattr(base, "_env", None)
        if gym_env is None or not hasattr(gym_env, "unwrapped"):
            raise TypeError(f"DynamicsShift needs a TorchRL GymEnv, got {type(base).__name__}")
        if base.batch_size.numel() != 1:
            raise TypeError(
                "DynamicsShift supports one (non-batched) gymnasium env; "
                f"got batch size {tuple(base.batch_size)}"
            )
        return gym_env.unwrapped

    def _bind(self) -> gym.Env:
        env = self._gym_env()
        if self._nominal is None:
            for p in self.params.values():
                p.bind(env)
            self._nominal = {n: p.read(env) for n, p in self.params.items()}
            self._set_params(self.scheduled_values(int(self._global_step)))
        return env

    def _set_params(self, values: Mapping[str, float]) -> None:
        env = self._gym_env()
        for name, value in values.items():
            self.params[name].write(env, value)

    # -------------------------------------------------------------------- public API
    @property
    def simulator(self) -> gym.Env:
        """The unwrapped gymnasium env whose physics this transform edits."""
        return self._gym_env()

    @property
    def global_step(self) -> int:
        """Real steps taken through this env since it was created (or restored)."""
        return int(self._global_step)

    @property
    def nominal(self) -> dict[str, float]:
        """The values the env had before any shift."""
        self._bind()
        assert self._nominal is not None
        return dict(self._nominal)

    def scheduled_values(self, step: int) -> dict[str, float]:
        """The values the schedule (and :meth:`set_values`) prescribe at a global step."""
        values = dict(self._nominal or {})
        values.update(self._manual)
        for shift in self.schedule:
            if shift.at_step <= step:
                values.update(shift.values)
        return values

    @property
    def values(self) -> dict[str, float]:
        """The values now in force in the simulator."""
        env = self._bind()
        return {n: p.read(env) for n, p in self.params.items()}

    def set_values(self, values: Mapping[str, float]) -> None:
        """Set parameters by hand (e.g. to mirror a training env in an eval env)."""
        unknown = [n for n in values if n not in self.params]
        if unknown:
            raise KeyError(
                f"DynamicsShift.set_values: untracked parameter(s) {unknown}; "
                f"tracked: {list(self.params)}"
            )
        self._bind()
        self._manual.update(values)
        self._set_params(values)

    def set_global_step(self, step: int) -> None:
        """Jump the step count (e.g. on resume) and apply the values in force there."""
        self._global_step.fill_(int(step))
        self._bind()
        self._set_params(self.scheduled_values(int(step)))

    @property
    def reset_rng_state(self) -> dict[str, Any] | None:
        """The gymnasium env's reset-RNG state just before its last reset.

        A checkpoint keeps it so that a resumed env, given this state back, starts the
        same episode (the same initial state) that the original env started then.
        """
        return copy.deepcopy(self._reset_rng)

    def rewind_reset_rng(self) -> None:
        """Put the env's reset RNG back to :attr:`reset_rng_state` (a no-op if none)."""
        if self._reset_rng is not None:
            self._gym_env().np_random.bit_generator.state = copy.deepcopy(self._reset_rng)

    def get_extra_state(self) -> dict[str, Any]:  # noqa: D102 (nn.Module state hook)
        return {"manual": dict(self._manual), "reset_rng": copy.deepcopy(self._reset_rng)}

    def set_extra_state(self, state: dict[str, Any]) -> None:  # noqa: D102
        self._manual = dict(state["manual"])
        self._reset_rng = copy.deepcopy(state["reset_rng"])

    def _load_from_state_dict(
        self, state_dict: Any, prefix: str, *args: Any, **kwargs: Any
    ) -> None:
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)
        if self.parent is not None:
            self.set_global_step(int(self._global_step))

    # ------------------------------------------------------------------ transform hooks
    def _write(self, td: TensorDictBase) -> TensorDictBase:
        env = self._bind()
        for name, param in self.params.items():
            td.set(
                keys.dynamics(name),
                torch.full(
                    (*td.batch_size, 1), param.read(env), dtype=torch.float32, device=td.device
                ),
            )
        return td

    def _reset_env_preprocess(self, tensordict: TensorDictBase | None) -> TensorDictBase | None:
        rng = self._gym_env().np_random
        self._reset_rng = dict(copy.deepcopy(rng.bit_generator.state))
        return super()._reset_env_preprocess(tensordict)

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        return self._write(tensordict_reset)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        self._global_step += 1
        step = int(self._global_step)
        if step in self._boundaries:
            self._set_params(self.scheduled_values(step))
        return self._write(next_tensordict)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        """Declare ``("dynamics", <param>)`` entries of shape ``[1]``."""
        device = observation_spec.device
        observation_spec[keys.DYNAMICS] = Composite(
            {n: Unbounded(shape=(1,), dtype=torch.float32, device=device) for n in self.params},
            shape=(),
            device=device,
        )
        return observation_spec

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:  # noqa: D102
        return tensordict
