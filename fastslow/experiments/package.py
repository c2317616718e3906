"""Pretrained agents that ship with fastslow, loaded by name through ``run.init_from``.

``run.init_from: pretrained:<name>`` starts a run from a checkpoint inside the package
(``fastslow/data/pretrained/<name>.pt``) instead of a run directory. Each file has a
sidecar ``<name>.json`` with its provenance (recipe, seed, commit, steps, evaluation
return, the command that made it), the pretraining run's config and the file's sha256,
which loading checks.

A packaged checkpoint is a run's checkpoint made small (:func:`export_pretrained`): the
learner whole (SAC with its targets and optimizers, the model and its optimizer), the
newest ``keep_real`` transitions of ``D_real`` (enough for the refits after a change),
no ``D_art`` (refilled by the first rollouts), the run's metrics lines up to the
checkpoint and its timings. Make one with::

    fastslow package RUN_DIR NAME [--keep-real 10000] [--out DIR]

With ``--out DIR`` the file goes to ``DIR/<name>.pt`` instead, beside its sidecar, and
runs start from it with ``run.init_from: DIR/<name>.pt`` (the paper's CPU-scale
pretrainings are kept that way, in ``docs/results/pretrained/``).
"""

from __future__ import annotations

import copy
import hashlib
import json
import re
import shutil
import tempfile
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from fastslow.config import Config, ConfigError, from_dict, to_dict
from fastslow.experiments.checkpoint import CheckpointError, CheckpointStore

__all__ = [
    "PACKAGED",
    "PREFIX",
    "export_pretrained",
    "is_packaged_file",
    "load_packaged",
    "packaged_path",
]

PREFIX = "pretrained:"
#: Where packaged checkpoints live.
PACKAGED = Path(__file__).resolve().parent.parent / "data" / "pretrained"


def packaged_path(name: str) -> Path:
    """The checkpoint file of a packaged name (``pretrained:<name>`` or ``<name>``)."""
    return PACKAGED / f"{name.removeprefix(PREFIX)}.pt"


def _rebuild(meta: dict[str, Any] | None, name: str) -> str:
    meta = meta or {}
    pretrain = meta.get("pretrain_command") or "fastslow run <a model-based SAC recipe>"
    return (
        f"rebuild it: pretrain with `{pretrain}`, then `fastslow package RUN_DIR {name}` "
        "on that run's directory (docs/quickstart.md)"
    )


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def is_packaged_file(path: Path) -> bool:
    """Whether ``path`` is a packaged checkpoint file (a ``.pt`` with its ``.json`` sidecar).

    A run's own checkpoint (``<run>/checkpoints/ckpt-*.pt``) has no sidecar.
    """
    return path.suffix == ".pt" and path.with_suffix(".json").is_file()


def load_packaged(spec: str | Path) -> tuple[Path, dict[str, Any], dict[str, Any]]:
    """Read and verify a packaged checkpoint.

    Args:
        spec: ``pretrained:<name>``, or the path of a packaged file made with ``--out``.

    Returns:
        The file, its sidecar (provenance and config) and the checkpoint payload.

    Raises:
        CheckpointError: If the file or its sidecar is missing, or the file's sha256 is
            not the sidecar's (a corrupted or replaced file); the message names the file
            and the command that rebuilds it.
    """
    if str(spec).startswith(PREFIX):
        name = str(spec).removeprefix(PREFIX)
        path = packaged_path(name)
    else:
        path = Path(spec)
        name = path.stem
    side = path.with_suffix(".json")
    meta = None
    if side.is_file():
        try:
            meta = json.loads(side.read_text(encoding="utf-8"))
            if not isinstance(meta, dict) or "config" not in meta or "sha256" not in meta:
                raise ValueError("it lacks 'config' or 'sha256'")
        except (OSError, ValueError) as exc:  # JSONDecodeError is a ValueError
            raise CheckpointError(
                f"run.init_from: {spec}: sidecar {side} is unreadable ({exc}); "
                + _rebuild(None, name)
            ) from exc
    if not path.is_file() or meta is None:
        missing = path if not path.is_file() else side
        folder = path.parent
        known = sorted(p.stem for p in folder.glob("*.pt")) if folder.is_dir() else []
        raise CheckpointError(
            f"run.init_from: {spec}: {missing} does not exist (packaged: {known or 'none'}); "
            + _rebuild(meta, name)
        )
    digest = _sha256(path)
    if digest != meta.get("sha256"):
        raise CheckpointError(
            f"run.init_from: {spec}: {path} is corrupted (sha256 {digest[:12]}..., its "
            f"sidecar {side.name} says {str(meta.get('sha256'))[:12]}...); " + _rebuild(meta, name)
        )
    try:
        payload = CheckpointStore.load(path)
    except CheckpointError as exc:
        raise CheckpointError(f"run.init_from: {spec}: {exc}; " + _rebuild(meta, name)) from exc
    return path, meta, payload


def _trim_buffer(state: dict[str, Any] | None, keep: int) -> dict[str, Any]:
    rows = None if state is None else state["rows"]
    if rows is None or keep == 0:
        return {"rows": None, "writer": {"_cursor": 0, "_write_count": 0}}
    rows = rows[-keep:].clone()
    n = int(rows.shape[0])
    return {"rows": rows, "writer": {"_cursor": n, "_write_count": n}}


def export_pretrained(
    run_dir: str | Path, name: str, *, keep_real: int = 10_000, out_dir: Path | None = None
) -> Path:
    """Make a packaged checkpoint of ``run_dir``'s last good checkpoint.

    Args:
        run_dir: A finished model-based SAC (or fast–slow) run.
        name: The package name (``run.init_from: pretrained:<name>``).
        keep_real: Newest ``D_real`` transitions kept.
        out_dir: Where the file and its sidecar go (default: the package's own
            ``fastslow/data/pretrained``); runs start from a file elsewhere with
            ``run.init_from: <out_dir>/<name>.pt``.

    Returns:
        The checkpoint file.
    """
    from fastslow.experiments.pretrained import load_pretrained

    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._-]*", name):
        raise ValueError(f"package name {name!r}: use letters, digits, '.', '_' and '-'")
    if keep_real < 0:
        raise ValueError(f"--keep-real must be >= 0, got {keep_real}")
    pre = load_pretrained(run_dir)
    payload = copy.copy(pre.payload)
    parts = dict(payload["parts"])
    if "learner" not in parts:
        raise ValueError(
            f"{run_dir}: no SAC learner in its checkpoint (a {pre.cfg.agent.kind} run)"
        )
    learner = dict(parts["learner"])
    real = learner["d_real"]
    capacity = pre.cfg.agent.buffer_size
    if real["writer"].get("_write_count", 0) > capacity:
        raise ValueError(
            f"{run_dir}: its D_real has wrapped (more than agent.buffer_size = {capacity} "
            "transitions); packaging keeps the newest rows by position and cannot do that here"
        )
    n_rows = 0 if real["rows"] is None else int(real["rows"].shape[0])
    learner["d_real"] = _trim_buffer(real, keep_real)
    kept = 0 if learner["d_real"]["rows"] is None else int(learner["d_real"]["rows"].shape[0])
    if "trainer" in learner:  # the kept rows keep their holdout assignment
        trainer = dict(learner["trainer"])
        trainer["row_offset"] = int(trainer.get("row_offset", 0)) + n_rows - kept
        # the split was drawn from the pretraining's seed (older checkpoints lack the key)
        trainer.setdefault("split_seed", pre.cfg.run.seed)
        learner["trainer"] = trainer
    if "d_art" in learner:
        learner["d_art"] = _trim_buffer(None, 0)
        learner["rolled"] = False  # the first rollout refills D_art with rollouts_initial
    parts["learner"] = learner
    payload["parts"] = parts
    payload["metrics"] = pre.metrics_prefix()
    evals = [json.loads(line) for line in payload["metrics"]]
    last = [r for r in evals if "eval/return_mean" in r][-1:]
    status = json.loads((pre.run_dir / "run.json").read_text(encoding="utf-8"))
    out_dir = PACKAGED if out_dir is None else out_dir
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{name}.pt"
    with tempfile.TemporaryDirectory() as tmp:
        written = CheckpointStore(tmp).save(pre.step, payload)
        shutil.move(str(written), path)
    meta = {
        "name": name,
        "recipe": status.get("recipe"),
        "seed": pre.cfg.run.seed,
        "steps": pre.step,
        "eval_return": last[0]["eval/return_mean"] if last else None,
        "eval_episodes": pre.cfg.agent.eval_episodes,
        "source_run": str(Path(run_dir).resolve()),
        "source_commit": (status.get("source") or {}).get("commit"),
        "kept_real_transitions": kept,
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "pretrain_command": " ".join(
            ["fastslow run", str(status.get("recipe")), *status.get("overrides", [])]
        ),
        "command": f"fastslow package {run_dir} {name} --keep-real {keep_real}"
        + ("" if out_dir == PACKAGED else f" --out {out_dir}"),
        "sha256": _sha256(path),
        "config": to_dict(pre.cfg),
    }
    path.with_suffix(".json").write_text(json.dumps(meta, indent=1) + "\n", encoding="utf-8")
    return path


def packaged_config(meta: dict[str, Any]) -> Config:
    """The pretraining run's config from a sidecar.

    Raises:
        CheckpointError: If this fastslow cannot read that config (e.g. a renamed key).
    """
    name = str(meta.get("name", "?"))
    try:
        return from_dict(meta["config"], source=f"{name}.json")
    except ConfigError as exc:
        raise CheckpointError(
            f"run.init_from: pretrained:{name}: {exc}; " + _rebuild(meta, name)
        ) from exc
