"""The refactor guard: the same recipe and seed give the same metrics on two code trees.

``run TREE OUT`` runs every agent kind on small Pendulum recipes (the tests' cheap
settings) with the fastslow package of ``TREE`` (a checkout, e.g. a ``git worktree`` of
the commit before a refactor) and writes the run directories under ``OUT``;
``compare OUT_A OUT_B`` says, run by run, whether every logged value (timings and
wall-clock stamps aside), the run summary and the model-error probe's numbers are
equal, and exits 1 where they are not.

    git worktree add /tmp/before <commit>
    python benchmarks/identity.py run /tmp/before /tmp/id-before
    python benchmarks/identity.py run . /tmp/id-after
    python benchmarks/identity.py compare /tmp/id-before /tmp/id-after
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from test_fast_slow import CHEAP as TESTS_CHEAP  # the tests' small recipe

#: The tests' small fast-slow recipe, with 2 evaluation episodes (so that the planners'
#: evaluations run batched), checkpoints and one thread.
CHEAP = [*TESTS_CHEAP, "agent.eval_episodes=2", "checkpoint.every=400", "run.threads=1"]
PRE = "{out}/sac_pre"
#: name -> overrides after CHEAP (runs in this order: later ones start from sac_pre)
CASES: dict[str, list[str]] = {
    "random": ["agent.kind=random"],
    "planner": ["agent.kind=planner", "planner.prior=zero"],
    "sac": ["agent.kind=sac", "sac.retrain_delay=200"],
    "sac_model_free": ["agent.kind=sac", "sac.model_based=false"],
    "fast_slow": [],
    "fast_slow_learned": ["switching.detector=learned"],
    "fast_slow_mbcd": ["switching.detector=mbcd", "switching.mbcd.min_steps=400"],
    "sac_pre": ["agent.kind=sac", "env.shifts=[]", "agent.total_steps=800"],
    "fast_slow_init": [f"run.init_from={PRE}"],
    "planner_init": ["agent.kind=planner", "planner.prior=zero", f"run.init_from={PRE}"],
    "model_error": ["agent.kind=model_error", f"run.init_from={PRE}"],
}


def run(tree: Path, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    recipe = str(Path(__file__).resolve().parent.parent / "recipes" / "quickstart_scratch.yaml")
    env = {**os.environ, "PYTHONPATH": str(tree.resolve()), "WANDB_MODE": "offline"}
    for name, extra in CASES.items():
        args = [*CHEAP, *(e.replace("{out}", str(out)) for e in extra)]
        args += [f"logging.root_dir={out}", f"logging.run_name={name}"]
        cmd = [sys.executable, "-m", "fastslow", "run", recipe, *args, "--no-progress"]
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
        print(f"{name}: rc {proc.returncode}", flush=True)
        if proc.returncode:
            print(proc.stderr[-2000:])


def _rows(path: Path) -> list[dict]:
    rows = [json.loads(line) for line in (path / "metrics.jsonl").read_text().splitlines()]
    return [{k: v for k, v in r.items() if k != "time" and not k.startswith("time/")} for r in rows]


def compare(a: Path, b: Path) -> int:
    bad = 0
    for name in CASES:
        ra, rb = a / name, b / name
        diffs = []
        xa, xb = _rows(ra), _rows(rb)
        if len(xa) != len(xb):
            diffs.append(f"{len(xa)} vs {len(xb)} metrics lines")
        for i, (u, v) in enumerate(zip(xa, xb, strict=False)):
            if u != v:
                keys = sorted(k for k in {*u, *v} if u.get(k) != v.get(k))
                diffs.append(f"line {i} step {u.get('step')}: {keys[:6]}")
                break
        sa = json.loads((ra / "run.json").read_text()).get("summary")
        sb = json.loads((rb / "run.json").read_text()).get("summary")
        if sa != sb:
            diffs.append("summary differs")
        if (ra / "model_error.json").exists() or (rb / "model_error.json").exists():
            ma, mb = (json.loads((r / "model_error.json").read_text()) for r in (ra, rb))
            if ma != mb:
                diffs.append("model_error.json differs")
        print(
            f"{name}: {'identical' if not diffs else 'DIFFERENT: ' + '; '.join(diffs)}"
            f" ({len(xa)} lines)"
        )
        bad += bool(diffs)
    return 1 if bad else 0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("tree", type=Path)
    r.add_argument("out", type=Path)
    c = sub.add_parser("compare")
    c.add_argument("a", type=Path)
    c.add_argument("b", type=Path)
    args = p.parse_args()
    if args.cmd == "run":
        run(args.tree, args.out)
        return 0
    return compare(args.a, args.b)


if __name__ == "__main__":
    sys.exit(main())
