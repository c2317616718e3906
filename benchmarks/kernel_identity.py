"""Does a committed run reproduce on this host? The same run under each of torch's CPU kernels.

    python benchmarks/kernel_identity.py [--capabilities default avx2] [--seed 0] \
        [--gravity 4.81] [--steps 30750] [--rows docs/results/data/fig7_learned_detector.csv] \
        [--prefix fig7_combined_learned/]

A run's numbers depend on the commit, the recipe, the seed, the thread count — and on which
of torch's CPU kernels computed them: on an AVX-512 host torch picks its AVX-512 kernels,
whose float results differ in the last bits from the AVX2 ones, and a learning run
amplifies those bits into other numbers. ``ATEN_CPU_CAPABILITY=avx2`` makes torch's own
(ATen) kernels AVX2 ones (``run.json``'s ``host.cpu_capability`` records ATen's level; the
BLAS and oneDNN libraries torch calls choose their instruction set themselves). This
script runs Fig. 7's combined agent (``recipes/paper/fig7_combined_cpu.yaml``, from the
kept pretraining of ``--seed``, at ``--gravity``, acting on ``switching.detector=learned``,
one thread) to ``--steps`` once per capability, each in a fresh process, and compares
every evaluation after the change with the committed row of the same run (``--rows``: the
combined agent on the surprise detector, run on 2026-12-23) — bitwise, or by how much it
differs. Until the
detector's alarm (the committed run of seed 0 at 4.81 never raised one) the agent acts
with SAC, so an evaluation after the change tests the SAC updates, the model fit and the
evaluation together. Report: ``benchmarks/results/kernel-identity-cpu.txt``; docs/runs.md
("Reproducing a run exactly") quotes it.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RECIPE = "recipes/paper/fig7_combined_cpu.yaml"


def committed(rows: Path, prefix: str, seed: int, gravity: str) -> tuple[dict[int, float], int]:
    """(step -> committed ``eval_return``, change step) of the one run of this seed and gravity.

    Raises:
        SystemExit: If ``rows`` holds no such run, or several (name the one with ``--prefix``).
    """
    with rows.open() as f:
        mine = [
            r
            for r in csv.DictReader(f)
            if r["agent"] == "combined"
            and r["run"].startswith(prefix)
            and int(r["seed"]) == seed
            and f"{float(r['gravity']):.2f}" == gravity
        ]
    names = sorted({r["run"] for r in mine})
    if len(names) != 1:
        raise SystemExit(
            f"{rows}: {len(names)} combined runs of seed {seed} at g = {gravity} under "
            f"--prefix {prefix!r} ({names}); expected one"
        )
    return {int(r["step"]): float(r["eval_return"]) for r in mine}, int(mine[0]["change_step"])


def run(capability: str, seed: int, gravity: str, steps: int, out: Path) -> tuple[dict, dict]:
    """Run once under ``capability`` in a fresh process: (step -> eval return, run.json host)."""
    env = dict(os.environ)
    env.pop("ATEN_CPU_CAPABILITY", None)
    if capability != "default":
        env["ATEN_CPU_CAPABILITY"] = capability
    cmd = [
        sys.executable,
        "-m",
        "fastslow",
        "run",
        RECIPE,
        "--no-progress",
        f"run.seed={seed}",
        f"env.shifts.0.gravity={gravity}",
        "switching.detector=learned",
        f"agent.total_steps={steps}",
        "run.threads=1",
        f"logging.root_dir={out}",
        f"logging.run_name={capability}",
    ]
    done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stderr[-2000:]}")
    evals = {}
    for line in (out / capability / "metrics.jsonl").read_text().splitlines():
        row = json.loads(line)
        if "eval/return_mean" in row:
            evals[int(row["step"])] = float(row["eval/return_mean"])
    status = json.loads((out / capability / "run.json").read_text())
    return evals, status["host"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--capabilities", nargs="+", default=["default", "avx2"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--gravity", default="4.81")
    ap.add_argument("--steps", type=int, default=30750)
    ap.add_argument(
        "--rows", type=Path, default=ROOT / "docs/results/data/fig7_learned_detector.csv"
    )
    ap.add_argument("--prefix", default="fig7_combined_learned/", help="the run's sweep")
    args = ap.parse_args()
    gravity = f"{float(args.gravity):.2f}"
    want, change = committed(args.rows, args.prefix, args.seed, gravity)
    from fastslow.experiments.rundir import source_commit

    print(
        f"# python benchmarks/kernel_identity.py --seed {args.seed} --gravity {gravity} "
        f"--steps {args.steps}\n# {RECIPE}, switching.detector=learned, one thread; against "
        f"{args.rows.relative_to(ROOT) if args.rows.is_relative_to(ROOT) else args.rows}; "
        f"fastslow/ of {source_commit()}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        for cap in args.capabilities:
            evals, host = run(cap, args.seed, gravity, args.steps, Path(tmp))
            print(f"ATEN_CPU_CAPABILITY={cap}: {host}")
            for step, value in sorted(evals.items()):
                if step <= change or step not in want:
                    continue
                gap = value - want[step]
                same = "bitwise equal" if gap == 0 else f"differs by {gap:+.4f}"
                print(f"  step {step}: {value!r} against the committed {want[step]!r}: {same}")


if __name__ == "__main__":
    main()
