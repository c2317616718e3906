"""The persistence detector beside the bias detector on the point mass (both watching).

    python benchmarks/persistence_pointmass.py > benchmarks/results/persistence-pointmass.txt

The settings of ``benchmarks/bias_pointmass.py``: ``fixed`` — a model fitted to 1,000
random transitions, 5,000 random steps, gravity changed at 4,000 (seeds 0-3, g = 3, 15,
3, 15; the persistence detector at its defaults); ``agent`` — model-based SAC learning
(the ``tests/test_watch.py`` run), gravity 9.81 -> 3 at step 900 and the same run without
a change, 1,200 steps, and without a change for 2,500 steps (seeds 0-5). In the learning
runs the persistence detector's reference is 10 scored episodes before the newest 3
(``tests/test_persistence.py``'s setting: 1,200 steps of 50-step episodes hold 24, too
few for the default 30 + 5). Prints the steps at which each detector flagged a change.
One thread. docs/fast_slow.md quotes the output.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from bias_pointmass import _alarms

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


def main() -> None:
    import torch
    from test_detector import point_mass_shift_rollout
    from test_persistence import SMALL
    from test_watch import _sac_run

    from fastslow.switching import PersistenceDetector

    torch.set_num_threads(1)
    for seed, g in [(0, 3.0), (1, 15.0), (2, 3.0), (3, 15.0)]:
        td = point_mass_shift_rollout(lambda m: PersistenceDetector(m), seed, g)
        flags = (td["next", "change"].reshape(-1).nonzero().flatten() + 1).tolist()
        print(f"fixed seed {seed} g {g}: persistent {flags}", flush=True)
    watch = "switching.watch=[bias, persistent]"
    for shifts, steps in (("[{at_step: 900, gravity: 3.0}]", 1200), ("[]", 1200), ("[]", 2500)):
        for seed in range(6):
            with tempfile.TemporaryDirectory() as d:
                rows = _sac_run(
                    str(ROOT), Path(d), "p", watch, f"run.seed={seed}", f"env.shifts={shifts}",
                    f"agent.total_steps={steps}", *SMALL,
                )  # fmt: skip
            print(
                f"agent seed {seed} shifts {shifts} steps {steps}: "
                f"bias {_alarms(rows, 'bias')} persistent {_alarms(rows, 'persistent')}",
                flush=True,
            )


if __name__ == "__main__":
    main()
