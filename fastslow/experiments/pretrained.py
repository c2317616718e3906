"""Start a run from another run's checkpoint: the shared pretraining of Figs. 6-8.

The paper compares agents "that have the identical model and SAC policy at the onset"
of a gravity change (Sec. IV-D). ``run.init_from: RUN_DIR`` gives a new run exactly
that: it takes over from the pretraining run's last good checkpoint

* the dynamics model and its optimizer, ``D_real`` (and, between agents that both have
  one, the whole MBPO learner: SAC's networks, targets, entropy coefficient and
  optimizers, ``D_art``);
* the real-step count (the env's shift schedule counts on from there), the evaluation
  schedule and the metrics written so far (copied into the new run, so each run
  directory holds its whole curve);

while its envs, planners and RNGs start fresh from the new ``run.seed``. A resume of such
a run restores its own checkpoints, as any run's.

``{seed}`` in the path stands for the new run's seed, so one sweep over seeds pairs
every adaptation run with the pretraining run of its seed.

What TorchRL offers for this is a module's ``load_state_dict``: it has no notion of
carrying a replay buffer, a step count and a metrics history from one experiment into
another of a different agent kind, so this module does it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fastslow.config import Config, ConfigError, load_config
from fastslow.experiments.checkpoint import CheckpointError, CheckpointStore, load_into
from fastslow.experiments.package import (
    PREFIX,
    is_packaged_file,
    load_packaged,
    packaged_config,
)

__all__ = ["InitError", "Pretrained", "check_compatible", "init_parts", "load_pretrained"]

#: Config keys that must agree for the model (and SAC) to carry over.
MODEL_KEYS = (
    "env.name",
    "model.ensemble_size",
    "model.num_elites",
    "model.hidden_layers",
    "model.hidden_size",
    "model.holdout_ratio",
    "model.holdout_split",
)
SAC_KEYS = ("sac.hidden_size", "sac.hidden_layers", "sac.model_based")
#: Parts the model-holding pretraining provides to agents that keep them separately.
MODEL_PARTS = ("model", "trainer", "d_real")


class InitError(ConfigError):
    """``run.init_from`` names something a run cannot start from; the message says why."""


@dataclass
class Pretrained:
    """A pretraining run's checkpoint, ready to initialise another run.

    Attributes:
        path: The checkpoint file.
        run_dir: The pretraining run's directory.
        cfg: The pretraining run's resolved config.
        payload: The checkpoint's contents.

    Examples:
        >>> import tempfile
        >>> try:
        ...     load_pretrained(tempfile.mkdtemp())
        ... except InitError as exc:
        ...     print(str(exc).split(":")[-1].strip())
        not a run directory (no config.yaml)
    """

    path: Path
    run_dir: Path
    cfg: Config
    payload: dict[str, Any]

    @property
    def step(self) -> int:
        """The real step the checkpoint was taken at."""
        return int(self.payload["step"])

    def metrics_prefix(self) -> list[str]:
        """The pretraining run's metrics lines up to the checkpoint."""
        if "metrics" in self.payload:  # a packaged checkpoint carries its own
            return list(self.payload["metrics"])
        path = self.run_dir / "metrics.jsonl"
        data = path.read_bytes()[: self.payload["metrics_bytes"]] if path.exists() else b""
        return [line for line in data.decode("utf-8").splitlines() if line.strip()]


def resolve_path(spec: str | Path, seed: int) -> Path:
    """``run.init_from`` with ``{seed}`` replaced by the run's seed."""
    return Path(str(spec).replace("{seed}", str(seed))).expanduser()


def load_pretrained(spec: str | Path, seed: int = 0) -> Pretrained:
    """Read the checkpoint ``run.init_from`` names.

    Args:
        spec: A run directory (its newest readable checkpoint), a checkpoint file
            inside one, ``pretrained:<name>`` (a checkpoint that ships with fastslow) or
            the path of a packaged file with its sidecar beside it
            (:mod:`fastslow.experiments.package`); ``{seed}`` is replaced by ``seed``.
        seed: The new run's seed.

    Raises:
        InitError: If the path is not a run or holds no readable checkpoint, or a
            packaged checkpoint is missing or corrupted.
    """
    key = "run.init_from"
    path = resolve_path(spec, seed)
    # a .pt outside a run's checkpoints/ is a packaged file (load_packaged names a
    # missing sidecar)
    packaged = is_packaged_file(path)
    packaged = packaged or (path.suffix == ".pt" and path.parent.name != "checkpoints")
    if str(spec).startswith(PREFIX) or packaged:
        try:
            file, meta, payload = load_packaged(str(spec) if str(spec).startswith(PREFIX) else path)
            cfg = packaged_config(meta)
        except (CheckpointError, ConfigError) as exc:
            raise InitError(str(exc)) from exc
        return Pretrained(path=file, run_dir=file.parent, cfg=cfg, payload=payload)
    if path.is_file():
        run_dir, ckpt = path.parent.parent, path
    else:
        run_dir, ckpt = path, None
    if not (run_dir / "config.yaml").is_file():
        where = path if path.exists() else f"{path} (does not exist)"
        raise InitError(f"{key}: {where}: not a run directory (no config.yaml)")
    try:
        cfg = load_config(run_dir / "config.yaml")
        if ckpt is None:
            payload = CheckpointStore(run_dir / "checkpoints").load_latest()
            ckpt = run_dir / "checkpoints" / f"ckpt-{payload['step']:09d}.pt"
        else:
            payload = CheckpointStore.load(ckpt)
    except CheckpointError as exc:
        raise InitError(f"{key}: cannot start from {run_dir}: {exc}") from exc
    return Pretrained(path=ckpt, run_dir=run_dir, cfg=cfg, payload=payload)


def _get(cfg: Config, dotted: str) -> Any:
    obj: Any = cfg
    for part in dotted.split("."):
        obj = getattr(obj, part)
    return obj


def check_compatible(cfg: Config, pre: Pretrained) -> None:
    """Raise :class:`InitError` if ``cfg`` cannot start from ``pre``.

    The model's architecture and env must agree; SAC's too when both agents train one;
    the new run must go on past the checkpoint's step.
    """
    parts = pre.payload["parts"]
    if "learner" not in parts and "model" not in parts:
        raise InitError(
            f"run.init_from: {pre.path} holds no dynamics model (written by a "
            f"{pre.cfg.agent.kind!r} agent); start from a planner, sac or fast_slow run"
        )
    keys = list(MODEL_KEYS)
    if cfg.agent.kind in ("sac", "fast_slow", "model_error"):
        if "learner" not in parts:
            raise InitError(
                f"run.init_from: agent.kind {cfg.agent.kind!r} needs a SAC policy, and "
                f"{pre.path} (a {pre.cfg.agent.kind!r} run) has none"
            )
        keys += SAC_KEYS
    differ = [
        f"{k}: {_get(pre.cfg, k)!r} there, {_get(cfg, k)!r} here"
        for k in keys
        if _get(pre.cfg, k) != _get(cfg, k)
    ]
    if differ:
        raise InitError(
            f"run.init_from: {pre.run_dir} was trained with other settings ("
            + "; ".join(differ)
            + ")"
        )
    if cfg.agent.kind != "model_error" and pre.step >= cfg.agent.total_steps:
        raise InitError(
            f"run.init_from: its checkpoint is at step {pre.step}, and agent.total_steps is "
            f"{cfg.agent.total_steps}: nothing would be left to run"
        )


def init_parts(parts: dict[str, Any], pre: Pretrained) -> None:
    """Load what carries over from ``pre`` into a fresh agent loop's parts.

    ``envs`` jump to the checkpoint's step (call before the collector is built),
    ``loop.step`` is set, ``log`` continues the pretraining run's timings and evaluates
    after the first episode (the level an agent starts from), and the learner (or the
    model, its trainer and ``D_real``) is loaded. Planners, generators and everything
    else keep their fresh state.
    """
    src = pre.payload["parts"]
    learner = src.get("learner")
    for name, obj in parts.items():
        if name == "envs":
            obj.start_at(pre.step, src.get("envs"), pre.cfg)
        elif name == "loop":
            obj.step = pre.step
            if hasattr(obj, "fitted"):
                obj.fitted = True
        elif name == "log" and "log" in src:
            load_into(obj, src["log"])
            obj.next_eval = pre.step + 1  # evaluate after the first episode, then as set
        elif name == "learner" and learner is not None:
            load_into(obj, learner)
        elif name in MODEL_PARTS:
            state = src[name] if name in src else (learner or {}).get(name)
            if state is None:
                raise InitError(f"run.init_from: {pre.path} holds no {name!r}")
            load_into(obj, state)
