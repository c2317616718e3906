"""Watching detectors on the point mass while model-based SAC learns (switching.watch).

    python benchmarks/watch_pointmass.py [RUN_ROOT]

Seeds 0-3 of the ``tests/test_watch.py`` run (gravity 9.81 -> 3 at step 900, 1,200
steps, MBCD with its context from step 300, the learned detector with 10 calibration
episodes); then ``benchmarks/detector_table.py`` on the runs. The figures in
docs/fast_slow.md ("Watching detectors") are this script's output, stored in
benchmarks/results/watch-pointmass.txt. One thread.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


def main() -> None:
    from test_watch import _sac_run

    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp())
    for seed in range(4):
        _sac_run(str(ROOT), out, f"s{seed}", "switching.watch=[mbcd, learned]", f"run.seed={seed}")
    table = [sys.executable, str(ROOT / "benchmarks" / "detector_table.py"), str(out)]
    print(subprocess.run(table, capture_output=True, text=True, check=True).stdout)


if __name__ == "__main__":
    main()
