"""Run the benchmark suite from a checkout: ``python benchmarks/run.py [--quick] [--only G]``.

The same as ``fastslow bench``; the suite itself lives in ``fastslow/bench/`` so that the
command works from any install. Reports land in the current directory.
"""

import sys

from fastslow.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", *sys.argv[1:]]))
