"""SIGKILL a run at random moments, resume it each time, compare with an uninterrupted run.

    python benchmarks/kill_resume.py [--kills 10] [--seed 0] [--out FILE]
    python benchmarks/kill_resume.py --recipe recipes/quickstart_scratch.yaml --no-tiny \\
        --kills 1 --after-checkpoint 4000 --out benchmarks/results/kill-resume-quickstart.json

Every run is its own ``python -m fastslow run`` process, as a user would start it, with
one torch thread (``run.threads=1``). First the recipe runs once to the end (the
reference). Then the same recipe runs again and is killed with SIGKILL (no handler, no
final checkpoint, no status update), resumed with ``fastslow run --resume RUN_DIR``,
killed again, and so on, ``--kills`` times; the last resume runs to the end.

Where each kill lands: by default at a uniformly random moment of the run's remaining
work. Once the process has (re)started the run (``run.json`` written, or a new entry in
its ``resumes``), the script waits ``U(0, T)`` seconds, where ``T`` is the reference's
training wall clock scaled by the share of steps left after the last checkpoint, and
kills the process if it is still running. A kill can so land anywhere in an episode's
collection, model fit, SAC updates, evaluation, a checkpoint write or a metrics line.
With ``--after-checkpoint STEP`` the one kill lands right after the checkpoint of
``STEP`` is on disk instead (the kill of ``tests/test_resume.py``).

The result: every line of the interrupted run's ``metrics.jsonl`` compared with the
reference's, with wall-clock timings (``time`` and ``time/*``) left out. The JSON report
(date, CPU, threads, command, git commit, the kills and the counts) goes to ``--out``.

The default recipe (``--tiny``, on) is the quickstart recipe made small: the fast-slow
agent on Pendulum-v1, 1,600 steps in 200-step episodes, the gravity change at step 800,
a checkpoint every 400 steps; about 30 s of training on one thread.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import random
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from fastslow.bench.common import machine_info
from fastslow.experiments import read_metrics

ROOT = Path(__file__).resolve().parent.parent

sys.path.insert(0, str(ROOT / "tests"))
from test_fast_slow import CHEAP  # noqa: E402 (the tests' small fast-slow recipe)

#: The quickstart recipe made small: ``tests/test_fast_slow.py``'s ``CHEAP``, with
#: a checkpoint every 400 steps.
TINY = [*CHEAP, "checkpoint.every=400"]


def launch(args: list[str], log: Path) -> subprocess.Popen[bytes]:
    """Start ``python -m fastslow run ARGS --no-progress``; stdout and stderr to ``log``."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "WANDB_MODE": "offline"}
    with open(log, "ab") as out:
        return subprocess.Popen(
            [sys.executable, "-m", "fastslow", "run", *args, "--no-progress"],
            stdout=out,
            stderr=subprocess.STDOUT,
            cwd=ROOT,
            env=env,
        )


def status(run: Path) -> dict[str, Any]:
    """``run.json`` (written atomically), or ``{}`` before it exists."""
    try:
        return json.loads((run / "run.json").read_text())
    except (OSError, json.JSONDecodeError):
        return {}


def values(run: Path) -> list[dict[str, Any]]:
    """The logged rows without wall-clock timings."""
    return [
        {k: v for k, v in row.items() if k != "time" and not k.startswith("time/")}
        for row in read_metrics(run)
    ]


def wait_started(proc: subprocess.Popen[bytes], run: Path, resumes: int | None) -> bool:
    """Wait until the process has (re)started the run; False if it exited first.

    Args:
        proc: The process.
        run: The run directory.
        resumes: ``None`` for a fresh run (wait for ``run.json``), else the number of
            entries in ``run.json``'s ``resumes`` that mark this resume as started.
    """
    while proc.poll() is None:
        st = status(run)
        if st and (resumes is None or len(st.get("resumes", [])) >= resumes):
            return True
        time.sleep(0.02)
    return False


def main() -> None:
    """Run the reference and the killed-and-resumed run; print and write the report."""
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n")[0],
        epilog="See the module docstring (benchmarks/kill_resume.py) for what is measured.",
    )
    parser.add_argument("--kills", type=int, default=10, help="SIGKILLs of the run (>= 1)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the kill moments")
    parser.add_argument(
        "--recipe", default="recipes/quickstart_scratch.yaml", help="recipe (relative to the repo)"
    )
    parser.add_argument(
        "--tiny",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="apply the small overrides of the module docstring (--no-tiny: the recipe as is)",
    )
    parser.add_argument("--override", action="append", default=[], help="one more override")
    parser.add_argument(
        "--after-checkpoint",
        type=int,
        default=None,
        metavar="STEP",
        help="kill once, right after the checkpoint of STEP is on disk (not at random)",
    )
    parser.add_argument("--workdir", type=Path, default=None, help="keep the runs here")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/kill-resume.json")
    args = parser.parse_args()
    if args.kills < 1:
        parser.error("--kills must be >= 1")
    if args.after_checkpoint is not None and args.kills != 1:
        parser.error("--after-checkpoint kills once: give --kills 1")
    overrides = [*(TINY if args.tiny else []), *args.override, "run.threads=1"]
    rng = random.Random(args.seed)
    work = args.workdir or Path(tempfile.mkdtemp(prefix="kill-resume-"))
    work.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    base = [args.recipe, *overrides, f"logging.root_dir={work}"]

    t0 = time.monotonic()
    proc = launch([*base, "logging.run_name=ref"], work / "ref.log")
    if proc.wait() != 0:
        sys.exit(f"the reference run failed; see {work / 'ref.log'}")
    ref_wall = time.monotonic() - t0
    ref = work / "ref"
    ref_rows = read_metrics(ref)
    total = int(status(ref)["steps"])
    train_s = float(ref_rows[-1]["time"])  # the run's own clock: training, no start-up
    print(f"reference: {len(ref_rows)} metrics lines, {total} steps, {ref_wall:.0f} s", flush=True)

    run = work / "killed"
    kills: list[dict[str, Any]] = []
    attempt, resumed = 0, 0
    t0 = time.monotonic()
    while True:
        fresh = attempt == 0
        cmd = [*base, "logging.run_name=killed"] if fresh else ["--resume", str(run)]
        before = status(run)
        from_step = int(before.get("checkpoint_step") or 0)
        proc = launch(cmd, work / "killed.log")
        if len(kills) < args.kills and wait_started(proc, run, None if fresh else resumed + 1):
            resumed += 0 if fresh else 1
            if args.after_checkpoint is not None:
                ckpt = run / "checkpoints" / f"ckpt-{args.after_checkpoint:09d}.pt"
                while not ckpt.exists() and proc.poll() is None:
                    time.sleep(0.02)
                delay = None
            else:
                left = max(total - from_step, 1) / total
                delay = rng.uniform(0.0, train_s * left)
                end = time.monotonic() + delay
                while time.monotonic() < end and proc.poll() is None:
                    time.sleep(0.01)
            if proc.poll() is None:
                proc.kill()
                proc.wait()
                st = status(run)
                kills.append(
                    {
                        "attempt": attempt,
                        "resumed_from_step": None if fresh else from_step,
                        "delay_s": None if delay is None else round(delay, 2),
                        "checkpoint_step_at_kill": st.get("checkpoint_step"),
                        "metrics_lines_at_kill": len(read_metrics(run))
                        if (run / "metrics.jsonl").exists()
                        else 0,
                    }
                )
                print(f"kill {len(kills)}: {kills[-1]}", flush=True)
                attempt += 1
                if st.get("status") == "finished":  # killed while plotting: nothing left
                    break
                continue
        rc = proc.wait()
        if rc != 0:
            sys.exit(f"attempt {attempt} exited {rc}; see {work / 'killed.log'}")
        break
    killed_wall = time.monotonic() - t0

    want, got = values(ref), values(run)
    equal = sum(a == b for a, b in zip(want, got, strict=False))
    final = status(run)
    result = {
        "kills": len(kills),
        "resumes": len(final.get("resumes", [])),
        "metrics_lines_reference": len(want),
        "metrics_lines_resumed": len(got),
        "metrics_lines_equal": equal,
        "equal": want == got,
        "status": final.get("status"),
        "reference_wall_s": round(ref_wall, 1),
        "reference_train_s": round(train_s, 1),
        "killed_and_resumed_wall_s": round(killed_wall, 1),
    }
    print(
        f"{len(kills)} SIGKILLs, {result['resumes']} resumes: {equal} of {len(want)} metrics "
        f"lines equal to the uninterrupted run ({'EQUAL' if want == got else 'DIFFERENT'})"
    )
    commit = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True, check=False
    ).stdout.strip()
    dirty = subprocess.run(
        ["git", "-C", str(ROOT), "status", "--porcelain", "--", "fastslow"],
        capture_output=True,
        text=True,
        check=False,
    ).stdout.strip()
    report = {
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "command": "python " + " ".join(sys.argv),
        "commit": commit,
        "fastslow_dirty": bool(dirty),
        "machine": {**machine_info(), "threads": 1},
        "recipe": args.recipe,
        "overrides": overrides,
        "seed": args.seed,
        "kill_mode": "after_checkpoint" if args.after_checkpoint is not None else "random",
        "after_checkpoint": args.after_checkpoint,
        "result": result,
        "kill_log": kills,
        "wall_s": round(time.monotonic() - started, 1),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1) + "\n")
    print(f"wrote {args.out}")
    if args.workdir is None:
        shutil.rmtree(work, ignore_errors=True)
    if want != got:
        sys.exit(1)


if __name__ == "__main__":
    main()
