"""Sweeps: one recipe over seeds and a grid of overrides, on one machine or on Ray.

``fastslow sweep RECIPE --seeds 0 1 2 --grid env.shifts.0.gravity=4.81,6.81`` expands
into one run per grid point and seed, named for what differs
(``<root>/<recipe stem>/gravity=4.81-s0``), and runs them as separate ``fastslow run``
processes: :class:`LocalLauncher` keeps ``jobs`` of them going on this machine (each
with ``threads`` torch threads), :class:`RayLauncher` hands them to a Ray cluster (a
local instance, or ``--address`` of a running one; run directories must then lie on a
file system every node sees).

A sweep launched again skips the runs that finished, resumes those that were stopped
(from their last checkpoint) and reports failed ones without retrying them unless asked
(``--retry-failed``: the failed directory is kept, renamed ``<name>.failed-<n>``).
Launch a sweep once at a time: two launches of the same sweep would run the same points.

Hydra's launchers or Ray Tune could start the processes, but neither knows a
fastslow run directory (finished, resumable, failed) nor names runs by their overrides,
and Ray Tune would own the training loop; a small launcher over ``fastslow run`` keeps
every run a plain run directory that ``fastslow plot`` reads.
"""

from __future__ import annotations

import itertools
import json
import os
import re
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from fastslow.config import ConfigError, load_config
from fastslow.experiments.package import PREFIX
from fastslow.experiments.pretrained import resolve_path

__all__ = [
    "LocalLauncher",
    "Point",
    "RayLauncher",
    "SweepError",
    "plan_sweep",
    "run_sweep",
    "stopped",
]


class SweepError(ValueError):
    """A sweep that cannot be planned; the message names the argument."""


@dataclass
class Point:
    """One run of a sweep: its overrides, directory and what the launch does with it.

    Attributes:
        name: The run's name, e.g. ``gravity=6.81-s0``.
        overrides: Every override the run gets (grid values, seed, directory).
        path: The run directory.
        action: ``run`` (new), ``resume`` (stopped), ``skip`` (finished), ``failed``
            (failed before; not retried) or ``restart`` (failed, or stopped before its
            first checkpoint: the old directory is renamed ``<name>.failed-<n>``).
        rc: The exit status of the launch (``None`` until run).
        seconds: Wall-clock of the launch.
        summary: The run's summary metrics (from ``run.json``) once it has ended.
    """

    name: str
    overrides: list[str]
    path: Path
    action: str = "run"
    rc: int | None = None
    seconds: float = 0.0
    summary: dict[str, Any] = field(default_factory=dict)


def _parse_grid(grid: Sequence[str]) -> list[tuple[str, list[str]]]:
    out = []
    for item in grid:
        key, sep, values = item.partition("=")
        if not sep or not key.strip() or not values.strip():
            raise SweepError(f"--grid {item!r}: expected KEY=V1,V2,... (e.g. run.seed=0,1)")
        out.append((key.strip(), [v.strip() for v in values.split(",") if v.strip()]))
    keys = [k for k, _ in out]
    if len(set(keys)) != len(keys):
        raise SweepError(f"--grid names a key twice: {keys}")
    return out


def _short_names(keys: Sequence[str]) -> dict[str, str]:
    last = [k.rsplit(".", 1)[-1] for k in keys]
    return {k: (s if last.count(s) == 1 else k) for k, s in zip(keys, last, strict=True)}


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.=+-]", "_", text)


def _status(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads((path / "run.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def _has_checkpoint(path: Path) -> bool:
    ckpts = path / "checkpoints"
    return ckpts.is_dir() and any(p.name.startswith("ckpt-") for p in ckpts.iterdir())


def plan_sweep(
    recipe: str | Path,
    *,
    overrides: Sequence[str] = (),
    seeds: Sequence[int] = (0,),
    grid: Sequence[str] = (),
    root: str | Path | None = None,
    retry_failed: bool = False,
) -> tuple[Path, list[Point]]:
    """Expand a sweep into its runs and decide what each launch does.

    Every point's config is loaded and validated here, before anything runs.

    Args:
        recipe: The recipe file.
        overrides: Overrides every run gets.
        seeds: ``run.seed`` values.
        grid: ``KEY=V1,V2,...`` items; the sweep is their product times ``seeds``.
        root: Directory of the sweep's runs; default ``<logging.root_dir>/<recipe stem>``.
        retry_failed: Start failed runs again (their directory is renamed aside).

    Returns:
        The sweep directory and its points.

    Raises:
        SweepError: If the grid is malformed or no seeds are given.
        fastslow.config.ConfigError: If a point's config is invalid (names the point).

    Examples:
        >>> import tempfile
        >>> root, points = plan_sweep("recipes/quickstart_scratch.yaml", seeds=[0, 1],
        ...                           grid=["env.shifts.0.gravity=5,15"],
        ...                           root=tempfile.mkdtemp())
        >>> [p.name for p in points]
        ['gravity=5-s0', 'gravity=5-s1', 'gravity=15-s0', 'gravity=15-s1']
    """
    if not seeds:
        raise SweepError("--seeds: give at least one seed")
    axes = _parse_grid(grid)
    base = load_config(recipe, list(overrides))
    sweep_dir = Path(root) if root is not None else Path(base.logging.root_dir) / Path(recipe).stem
    short = _short_names([k for k, _ in axes])
    points = []
    for values in itertools.product(*[v for _, v in axes]):
        assigned = [f"{k}={v}" for (k, _), v in zip(axes, values, strict=True)]
        label = "-".join(_safe(f"{short[k]}={v}") for (k, _), v in zip(axes, values, strict=True))
        for seed in seeds:
            name = f"{label}-s{seed}" if label else f"s{seed}"
            ov = [
                *overrides,
                *assigned,
                f"run.seed={seed}",
                f"logging.root_dir={sweep_dir}",
                f"logging.run_name={name}",
            ]
            try:
                cfg = load_config(recipe, ov)
            except ConfigError as exc:
                raise ConfigError(f"sweep point {name}: {exc}") from exc
            if cfg.run.init_from is not None and not cfg.run.init_from.startswith(PREFIX):
                pre = resolve_path(cfg.run.init_from, seed)
                if not (pre / "config.yaml").is_file() and not pre.is_file():
                    raise SweepError(
                        f"sweep point {name}: run.init_from {pre} is not a run directory "
                        "or a packaged checkpoint file; "
                        "run the pretraining first (its recipe's comment says how)"
                    )
            points.append(Point(name=name, overrides=ov, path=sweep_dir / name))
    for p in points:
        status = _status(p.path)
        if status is None and not p.path.exists():
            p.action = "run"
        elif status is not None and status.get("status") == "finished":
            p.action = "skip"
        elif status is not None and status.get("status") == "failed" and not retry_failed:
            p.action = "failed"
        elif status is not None and status.get("status") != "failed" and _has_checkpoint(p.path):
            p.action = "resume"
        else:  # a failed run to retry, or a directory with nothing to resume from
            p.action = "restart"
    return sweep_dir, points


def stopped(rc: int | None) -> bool:
    """Whether a run's exit status says it was stopped by Ctrl-C (130, or SIGINT itself).

    ``fastslow run`` checkpoints and exits 130 on Ctrl-C; its directory then resumes.

    Examples:
        >>> stopped(130), stopped(-2), stopped(1), stopped(0)
        (True, True, False, False)
    """
    return rc in (130, -2)


def _set_aside(path: Path) -> Path:
    n = 1
    while path.with_name(f"{path.name}.failed-{n}").exists():
        n += 1
    return path.rename(path.with_name(f"{path.name}.failed-{n}"))


def command(recipe: str | Path, point: Point) -> list[str]:
    """The ``fastslow run`` command line of a point (a new run or a resume)."""
    exe = [sys.executable, "-m", "fastslow", "run"]
    if point.action == "resume":
        return [*exe, "--resume", str(point.path), "--no-progress"]
    return [*exe, str(recipe), *point.overrides, "--no-progress"]


def _job_env(threads: int) -> dict[str, str]:
    env = dict(os.environ)
    env.update(
        OMP_NUM_THREADS=str(threads),
        MKL_NUM_THREADS=str(threads),
        WANDB_SILENT="true",
    )
    return env


#: ``done(i, rc, seconds)``: job ``i`` of the list ended with exit status ``rc``.
JobDone = Callable[[int, int, float], object]


class Launcher(Protocol):
    """Runs a list of commands; calls ``done(i, rc, seconds)`` as each ends."""

    def launch(self, jobs: list[tuple[list[str], Path]], done: JobDone) -> None: ...


class LocalLauncher:
    """Runs commands as subprocesses on this machine, ``jobs`` at a time.

    Each command's output goes to its log file.

    Args:
        jobs: Processes at once.
        threads: Torch threads per process.

    Examples:
        >>> import sys, tempfile
        >>> log = tempfile.mktemp()
        >>> ends = []
        >>> LocalLauncher(jobs=2).launch([([sys.executable, "-c", "print(1)"], log)],
        ...                              lambda i, rc, s: ends.append((i, rc)))
        >>> ends
        [(0, 0)]
    """

    def __init__(self, jobs: int = 1, threads: int = 1) -> None:
        if jobs < 1 or threads < 1:
            raise SweepError(f"--jobs and --threads must be >= 1, got {jobs} and {threads}")
        self.jobs, self.threads = jobs, threads

    def launch(self, jobs: list[tuple[list[str], Path]], done: JobDone) -> None:
        """Run every command; return when all have ended."""
        pending = list(enumerate(jobs))
        running: dict[int, tuple[subprocess.Popen, float, Any]] = {}
        env = _job_env(self.threads)
        try:
            while pending or running:
                while pending and len(running) < self.jobs:
                    i, (cmd, log) = pending.pop(0)
                    Path(log).parent.mkdir(parents=True, exist_ok=True)
                    fh = open(log, "w", encoding="utf-8")  # noqa: SIM115
                    proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env)
                    running[i] = (proc, time.monotonic(), fh)
                for i, (proc, t0, fh) in list(running.items()):
                    if proc.poll() is not None:
                        fh.close()
                        del running[i]
                        done(i, proc.returncode, time.monotonic() - t0)
                time.sleep(0.2)
        finally:  # Ctrl-C: every run gets its own Ctrl-C (it checkpoints and stops)
            for proc, _, fh in running.values():
                proc.wait()
                fh.close()


def _ray_job(cmd: list[str], log: str, env: dict[str, str]) -> tuple[int, float]:
    t0 = time.monotonic()
    Path(log).parent.mkdir(parents=True, exist_ok=True)
    with open(log, "w", encoding="utf-8") as fh:
        rc = subprocess.call(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env)
    return rc, time.monotonic() - t0


class RayLauncher:
    """Runs commands as Ray tasks: a local Ray instance, or an existing cluster.

    Each task reserves ``threads`` CPUs, so Ray runs as many at once as the cluster's
    CPUs allow. Needs the ``ray`` extra (``pip install -e ".[ray]"``); paths must be
    valid on every node (a shared file system).

    Args:
        address: ``ray.init`` address (``auto``, ``ray://host:10001``); ``None`` starts a
            local instance.
        threads: Torch threads (and Ray CPUs) per run.
        num_cpus: CPUs of a local instance; ``None`` lets Ray count them.
    """

    def __init__(
        self, address: str | None = None, threads: int = 1, num_cpus: int | None = None
    ) -> None:
        try:
            import ray  # noqa: F401
        except ImportError as exc:
            raise SweepError('--launcher ray needs Ray: pip install -e ".[ray]"') from exc
        self.address, self.threads, self.num_cpus = address, threads, num_cpus

    def launch(self, jobs: list[tuple[list[str], Path]], done: JobDone) -> None:
        """Submit every command; return when all have ended."""
        import ray

        started = not ray.is_initialized()
        if started:
            kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
            if self.address is not None:
                kwargs["address"] = self.address
            elif self.num_cpus is not None:
                kwargs["num_cpus"] = self.num_cpus
            ray.init(**kwargs)
        try:
            task = ray.remote(num_cpus=self.threads)(_ray_job)
            env = _job_env(self.threads)
            refs = {task.remote(cmd, str(log), env): i for i, (cmd, log) in enumerate(jobs)}
            while refs:
                ready, _ = ray.wait(list(refs), num_returns=1)
                i = refs.pop(ready[0])
                rc, seconds = ray.get(ready[0])
                done(i, rc, seconds)
        finally:
            if started:
                ray.shutdown()


def _summary(path: Path) -> dict[str, Any]:
    status = _status(path) or {}
    return dict(status.get("summary") or {})


def run_sweep(
    recipe: str | Path,
    points: list[Point],
    launcher: Launcher,
    *,
    sweep_dir: Path,
    echo: Callable[[str], object] = print,
) -> list[Point]:
    """Launch the points that need it; record the sweep in ``<sweep_dir>/sweep.json``.

    Returns:
        The points, with ``rc`` and ``seconds`` set for those that ran.
    """
    for p in points:
        if p.action == "restart":
            echo(f"moved   {p.path} -> {_set_aside(p.path).name}")
    todo = [p for p in points if p.action in ("run", "resume", "restart")]
    for p in points:
        if p.action == "skip":
            echo(f"skip    {p.name} (finished)")
        elif p.action == "failed":
            echo(f"failed  {p.name} (failed before; see {p.path}/run.json, --retry-failed)")
    jobs = [(command(recipe, p), sweep_dir / f"{p.name}.log") for p in todo]
    count = [0]

    def done(i: int, rc: int, seconds: float) -> None:
        p = todo[i]
        p.rc, p.seconds = rc, seconds
        p.summary = _summary(p.path)
        count[0] += 1
        ret = p.summary.get("eval/return_mean")
        extra = f", eval return {ret:.1f}" if isinstance(ret, (int, float)) else ""
        if rc == 0:
            word = "done"
        elif stopped(rc):  # Ctrl-C: the run checkpointed; the next launch resumes it
            word = f"stopped (exit {rc}; launched again, the sweep resumes it)"
        else:
            word = f"FAILED (exit {rc}; log {sweep_dir / (p.name + '.log')})"
        echo(f"[{count[0]}/{len(todo)}] {word:6s} {p.name} in {seconds:.0f} s{extra}")

    for p in todo:
        echo(f"{p.action:7s} {p.name}")
    sweep_dir.mkdir(parents=True, exist_ok=True)
    if jobs:
        launcher.launch(jobs, done)
    manifest = {
        "recipe": str(recipe),
        "points": [
            {"name": p.name, "overrides": p.overrides, "action": p.action, "rc": p.rc}
            for p in points
        ],
    }
    (sweep_dir / "sweep.json").write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
    return points
