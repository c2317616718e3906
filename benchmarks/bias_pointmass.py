"""The residual-bias detector against MBCD's on the point mass (both watching).

    python benchmarks/bias_pointmass.py > benchmarks/results/bias-pointmass.txt

Three settings, seeds 0-5 where not said: ``fixed`` — a model fitted to 1,000 random
transitions, 5,000 random steps, gravity changed at 4,000 (seeds 0-3, g = 3, 15, 3, 15;
bias detector only); ``agent`` — model-based SAC learning (the ``tests/test_watch.py``
run), gravity 9.81 -> 3 at step 900, and the same run without a change, 1,200 steps;
``long`` — the same learning run without a change for 2,500 steps. Prints the steps at
which each detector flagged a change. One thread. docs/fast_slow.md quotes the output.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


def _alarms(rows: list[dict], name: str) -> list[int]:
    return [r[f"watch/{name}/alarm_at"] for r in rows if f"watch/{name}/alarm_at" in r]


def main() -> None:
    from test_detector import point_mass_shift_rollout
    from test_watch import _sac_run

    from fastslow.switching import BiasDetector

    for seed, g in [(0, 3.0), (1, 15.0), (2, 3.0), (3, 15.0)]:
        td = point_mass_shift_rollout(lambda m: BiasDetector(m), seed, g)
        flags = (td["next", "change"].reshape(-1).nonzero().flatten() + 1).tolist()
        print(f"fixed seed {seed} g {g}: bias {flags}", flush=True)
    watch = "switching.watch=[bias, mbcd]"
    for seed in range(6):
        for shifts, steps in (("[{at_step: 900, gravity: 3.0}]", 1200), ("[]", 1200), ("[]", 2500)):
            rows = _sac_run(
                str(ROOT), Path(tempfile.mkdtemp()), "w", watch, f"run.seed={seed}",
                f"env.shifts={shifts}", f"agent.total_steps={steps}",
            )  # fmt: skip
            kind = "long" if steps == 2500 else "agent"
            print(
                f"{kind} seed {seed} shifts {shifts} steps {steps}: bias {_alarms(rows, 'bias')} "
                f"mbcd {_alarms(rows, 'mbcd')}",
                flush=True,
            )


if __name__ == "__main__":
    main()
