"""Run directories: the resolved config, a metrics file and the run's status.

Layout of one run::

    runs/<run_name>/
      config.yaml      the resolved recipe (load it back with fastslow.config.load_config)
      run.json         status (running | finished | interrupted | failed), recipe, overrides,
                       seed, versions, the git commit of the code and the host's CPU kernels
                       (and those of each resume), start/end times, W&B run id
      metrics.jsonl    one JSON object per line: {"step": ..., "time": ..., "<group>/<name>": ...}
      checkpoints/     ckpt-<step>.pt: the run's whole state (see fastslow.experiments.checkpoint)
      metrics.discarded.jsonl
                       lines a killed run wrote after its last checkpoint (set aside on resume)
      curve.png        the learning curve, written when the run ends
      wandb/           the W&B run, when logging.wandb.enabled

The metrics file is ours, not TorchRL's ``CSVLogger``: that one writes one file per
scalar, while a plot or a resume wants every metric of a step on one line, flushed as
it is written so that a killed run leaves a readable file. W&B goes through TorchRL's
``WandbLogger``.
"""

from __future__ import annotations

import json
import math
import os
import time
import warnings
from collections.abc import Mapping
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from fastslow.config import Config, WandbConfig, to_dict, to_yaml

__all__ = ["MetricsLogger", "RunDir", "cut_metrics", "read_metrics"]


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def cpu_model() -> str:
    """The CPU's model name and its bfloat16 matmul units, from ``/proc/cpuinfo`` (Linux).

    Elsewhere (no ``/proc/cpuinfo``) Python's ``platform.processor()`` or the machine type.
    """
    import platform

    try:
        text = Path("/proc/cpuinfo").read_text(encoding="utf-8")
    except OSError:
        return platform.processor() or platform.machine()
    lines = text.splitlines()
    name = next((ln.split(":", 1)[1].strip() for ln in lines if ln.startswith("model name")), None)
    if name is None:
        return platform.processor() or platform.machine()
    flags = next((ln.split(":", 1)[1].split() for ln in lines if ln.startswith("flags")), [])
    bf16 = [f for f in ("amx_bf16", "avx512_bf16") if f in flags]
    return f"{name} ({', '.join(bf16) or 'no bf16 units'})"


def host_info() -> dict[str, Any]:
    """The CPU a run computes on and the kernels torch picked for it.

    ``{"cpu": cpu_model(), "cpu_capability": "AVX512" | "AVX2" | ..., "aten_cpu_capability":
    <the ATEN_CPU_CAPABILITY variable, or None>}``; ``cpu_capability`` is the level of
    torch's own (ATen) kernels (the BLAS and oneDNN libraries it calls choose theirs
    themselves). Recorded in ``run.json`` at the start and at each resume, beside the
    commit, because the kernels are part of what a run's numbers depend on: the same
    commit, recipe and seed gave other evaluations (from the first one on) with torch's
    AVX-512 kernels than with its AVX2 ones on an AMD EPYC, and ``ATEN_CPU_CAPABILITY=avx2``
    there reproduced a committed run bit for bit (``benchmarks/kernel_identity.py``;
    docs/runs.md, "Reproducing a run exactly").

    Examples:
        >>> sorted(host_info())
        ['aten_cpu_capability', 'cpu', 'cpu_capability']
    """
    import torch

    return {
        "cpu": cpu_model(),
        "cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "aten_cpu_capability": os.environ.get("ATEN_CPU_CAPABILITY"),
    }


def source_commit() -> dict[str, Any] | None:
    """The git commit of the fastslow code that runs, and whether it had local changes.

    ``{"commit": <sha>, "dirty": bool}`` where the package lives in a git checkout (an
    editable install), else ``None``. Recorded in ``run.json`` at the start and at each
    resume, so every result names the code it came from.
    """
    import subprocess

    import fastslow

    root = Path(fastslow.__file__).resolve().parent.parent
    if not (root / ".git").exists():
        return None
    try:
        sha = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--", "fastslow"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": sha, "dirty": bool(dirty)}


class RunDir:
    """A run's directory on disk.

    Args:
        path: The directory; it must not exist yet or be empty.

    Examples:
        >>> import tempfile
        >>> from fastslow.config import Config
        >>> rd = RunDir.create(Config(), root=tempfile.mkdtemp(), name="demo")
        >>> sorted(p.name for p in rd.path.iterdir())
        ['config.yaml', 'run.json']
        >>> rd.status()
        'running'
    """

    CONFIG = "config.yaml"
    STATUS = "run.json"
    METRICS = "metrics.jsonl"

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    @classmethod
    def create(
        cls,
        cfg: Config,
        *,
        root: str | Path | None = None,
        name: str,
        recipe: str | None = None,
        overrides: list[str] | None = None,
    ) -> RunDir:
        """Make the directory, write the resolved config and a ``running`` status.

        Raises:
            FileExistsError: If the directory exists and is not empty; nothing in it is
                touched.
        """
        import fastslow

        path = Path(root if root is not None else cfg.logging.root_dir) / name
        if path.exists() and any(path.iterdir()):
            raise FileExistsError(
                f"run directory {path} already exists and is not empty; "
                "choose another logging.run_name"
            )
        path.mkdir(parents=True, exist_ok=True)
        rd = cls(path)
        rd.write_config(cfg)
        import torch
        import torchrl

        rd.write_status(
            {
                "status": "running",
                "recipe": recipe,
                "overrides": list(overrides or []),
                "seed": cfg.run.seed,
                "started": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                "versions": {
                    "fastslow": fastslow.__version__,
                    "torch": torch.__version__,
                    "torchrl": torchrl.__version__,
                },
                "source": source_commit(),
                "host": host_info(),
            }
        )
        return rd

    def write_config(self, cfg: Config) -> None:
        """Replace ``config.yaml`` atomically with the resolved config."""
        _atomic_write(self.path / self.CONFIG, to_yaml(cfg))

    def read_status(self) -> dict[str, Any]:
        """The contents of ``run.json``."""
        return json.loads((self.path / self.STATUS).read_text(encoding="utf-8"))

    def status(self) -> str:
        """``running``, ``finished``, ``interrupted`` or ``failed``."""
        return str(self.read_status()["status"])

    def write_status(self, data: Mapping[str, Any]) -> None:
        """Replace ``run.json`` atomically."""
        _atomic_write(self.path / self.STATUS, json.dumps(dict(data), indent=2) + "\n")

    def update_status(self, **fields: Any) -> None:
        """Merge fields into ``run.json`` atomically."""
        data = self.read_status() if (self.path / self.STATUS).exists() else {}
        data.update(fields)
        self.write_status(data)

    def finish(self, status: str, **fields: Any) -> None:
        """Record the end of the run."""
        self.update_status(
            status=status, ended=datetime.now(timezone.utc).isoformat(timespec="seconds"), **fields
        )

    @property
    def metrics_path(self) -> Path:
        """Path of ``metrics.jsonl``."""
        return self.path / self.METRICS


def _clean(value: Any) -> Any:
    if hasattr(value, "item") and getattr(value, "numel", lambda: 1)() == 1:
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value


class MetricsLogger:
    """Writes metrics to ``metrics.jsonl`` and, when enabled, to a W&B run.

    Each :meth:`log` call writes one line with the real-env step, the wall time since
    the logger started and the given metrics (named ``group/name``: ``train/…``,
    ``eval/…``, ``env/…``). Strings (such as the acting system, ``fast``/``slow``)
    go to the file; W&B gets the numbers.

    Args:
        run_dir: The run's directory.
        wandb: W&B settings; ``None`` or ``enabled: false`` for none.
        config: The resolved config, attached to the W&B run.
        name: The W&B run name.
        group: The W&B group (e.g. the recipe name).
        resume_id: The W&B run id of the run being resumed (it continues that W&B run).
        elapsed: Seconds already run (a resumed run's clock goes on from there).

    Examples:
        >>> import tempfile
        >>> from fastslow.config import Config
        >>> rd = RunDir.create(Config(), root=tempfile.mkdtemp(), name="demo")
        >>> with MetricsLogger(rd) as log:
        ...     log.log(250, {"train/episode_return": -31.5, "agent/mode": "random"})
        >>> read_metrics(rd.metrics_path)[0]["train/episode_return"]
        -31.5
    """

    def __init__(
        self,
        run_dir: RunDir,
        wandb: WandbConfig | None = None,
        *,
        config: Config | None = None,
        name: str | None = None,
        group: str | None = None,
        resume_id: str | None = None,
        elapsed: float = 0.0,
    ) -> None:
        self.run_dir = run_dir
        self._fh = open(run_dir.metrics_path, "a", encoding="utf-8")  # noqa: SIM115
        self._t0 = time.monotonic() - elapsed
        self.wandb = None
        self.wandb_id: str | None = None
        if wandb is not None and wandb.enabled:
            self.wandb, mode = _make_wandb(
                run_dir,
                wandb,
                config=config,
                name=name,
                group=wandb.group or group,
                resume_id=resume_id,
            )
            self.wandb_id = self.wandb.experiment.id
            run_dir.update_status(wandb_id=self.wandb_id, wandb_mode=mode)

    def log(self, step: int, metrics: Mapping[str, Any]) -> None:
        """Record metrics at a real-env step."""
        row = {"step": int(step), "time": round(time.monotonic() - self._t0, 3)}
        row.update({k: _clean(v) for k, v in metrics.items()})
        self.log_row(row)

    def log_row(self, row: Mapping[str, Any]) -> None:
        """Write a whole metrics line as it is, ``step`` and ``time`` included.

        A run started from another run's checkpoint copies that run's lines with it.
        """
        self._fh.write(json.dumps(dict(row)) + "\n")
        self._fh.flush()
        if self.wandb is not None:
            numbers = {
                k: v
                for k, v in row.items()
                if k not in ("step", "time")
                and isinstance(v, (int, float))
                and not isinstance(v, bool)
            }
            if numbers:
                self.wandb.log_metrics(numbers, step=int(row["step"]))

    @property
    def elapsed(self) -> float:
        """Seconds since the run started (across resumes)."""
        return time.monotonic() - self._t0

    def tell(self) -> int:
        """Bytes written to ``metrics.jsonl`` so far (a checkpoint records it)."""
        self._fh.flush()
        return self._fh.tell()

    def rewind(self, nbytes: int) -> None:
        """Cut the metrics file back to ``nbytes`` (see :func:`cut_metrics`)."""
        self._fh.flush()
        cut_metrics(self.run_dir, nbytes)

    def close(self) -> None:
        """Flush and close the file; finish the W&B run."""
        if not self._fh.closed:
            self._fh.close()
        if self.wandb is not None:
            self.wandb.experiment.finish()
            self.wandb = None

    def __enter__(self) -> MetricsLogger:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def _wandb_reachable(timeout: float = 3.0) -> str | None:
    """Why W&B online mode cannot work right now, or None if it may."""
    import socket
    from urllib.parse import urlparse

    if not (os.environ.get("WANDB_API_KEY") or _netrc_has_wandb()):
        return "no W&B API key (set WANDB_API_KEY or run `wandb login`)"
    url = urlparse(os.environ.get("WANDB_BASE_URL", "https://api.wandb.ai"))
    host, port = url.hostname or "api.wandb.ai", url.port or (443 if url.scheme != "http" else 80)
    try:
        with socket.create_connection((host, port), timeout=timeout):
            return None
    except OSError as exc:
        return f"cannot reach {host}:{port} ({exc})"


def _netrc_has_wandb() -> bool:
    import netrc

    try:
        hosts = netrc.netrc().hosts
    except (OSError, netrc.NetrcParseError):
        return False
    return any("wandb" in h for h in hosts)


def _run_tags(config: Config | None) -> list[str]:
    """W&B tags ``gravity=<g>`` (the last scheduled value, else 9.81) and ``seed=<s>``."""
    if config is None:
        return []
    grav = [
        s.gravity
        for s in config.env.shifts
        if s.gravity is not None and s.at_step < config.agent.total_steps
    ]
    return [f"gravity={grav[-1] if grav else 9.81:g}", f"seed={config.run.seed}"]


def _make_wandb(
    run_dir: RunDir,
    cfg: WandbConfig,
    *,
    config: Config | None,
    name: str | None,
    group: str | None,
    resume_id: str | None = None,
) -> tuple[Any, str]:
    from torchrl.record.loggers import WandbLogger

    mode = cfg.mode
    if mode == "online":
        why = _wandb_reachable()
        if why is not None:
            warnings.warn(
                f"logging.wandb.mode=online but {why}; logging offline instead "
                f"(sync later with `wandb sync {run_dir.path / 'wandb'}`)",
                stacklevel=3,
            )
            mode = "offline"
    os.environ.setdefault("WANDB_SILENT", "true")
    resume: dict[str, Any] = {"id": resume_id, "resume": "allow"} if resume_id else {}
    logger = WandbLogger(
        exp_name=name or run_dir.path.name,
        offline=mode == "offline",
        save_dir=str(run_dir.path),
        project=cfg.project,
        entity=cfg.entity,
        group=group,
        tags=[*cfg.tags, *_run_tags(config)] or None,
        config=to_dict(config) if config is not None else None,
        mode=mode,
        log_env_packages=False,
        settings={"init_timeout": 30, "console": "off"},
        **resume,
    )
    return logger, mode


def cut_metrics(run_dir: RunDir, nbytes: int) -> int:
    """Cut ``metrics.jsonl`` back to its first ``nbytes`` bytes (a checkpoint's length).

    What a killed run wrote after its last checkpoint is not lost: it is appended to
    ``metrics.discarded.jsonl`` next to it, and the resumed run writes those steps anew.

    Returns:
        The number of bytes moved aside.
    """
    path = run_dir.metrics_path
    data = path.read_bytes() if path.exists() else b""
    if len(data) < nbytes:
        raise ValueError(
            f"{path} holds {len(data)} bytes but the checkpoint recorded {nbytes}; "
            "the metrics file was shortened after the checkpoint was written"
        )
    tail = data[nbytes:]
    if tail:
        with open(run_dir.path / "metrics.discarded.jsonl", "ab") as fh:
            fh.write(tail)
            fh.flush()
            os.fsync(fh.fileno())
        with open(path, "r+b") as fh:
            fh.truncate(nbytes)
            fh.flush()
            os.fsync(fh.fileno())
    return len(tail)


def read_metrics(path: str | Path) -> list[dict[str, Any]]:
    """Read a ``metrics.jsonl`` file, skipping a last line cut short by a crash.

    Args:
        path: The file, or the run directory that holds it.

    Returns:
        One dict per logged row, in order.
    """
    path = Path(path)
    if path.is_dir():
        path = path / RunDir.METRICS
    rows = []
    lines = path.read_text(encoding="utf-8").splitlines()
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            if i == len(lines) - 1:  # the process died mid-write
                break
            raise
    return rows
