"""The SAC-update share of a recipe's wall clock with our loss and with TorchRL's.

    python benchmarks/e2e_loss_pair.py RECIPE OUT_DIR [OVERRIDE ...] > benchmarks/results/<name>.txt

Runs ``RECIPE`` twice side by side, one thread each (``fastslow run``, a process per
run): with ``sac.loss=fast`` (the default: ``FastSACLoss``, ``sample_transitions``,
``FastSoftUpdate``, ``PlainActor``, the one Adam call) and with ``sac.loss=torchrl``
(TorchRL's ``SACLoss``, ``ReplayBuffer.sample`` and ``SoftUpdate``), then prints each
run's profile (:func:`fastslow.bench.e2e.profile`: seconds and shares of SAC updates,
model fits, evaluation, acting, real env) and the ratio of their SAC-update seconds.
"""

from __future__ import annotations

import subprocess
import sys
from datetime import UTC, datetime
from pathlib import Path

from fastslow.bench.e2e import profile

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sac_bound import header

LOSSES = ("fast", "torchrl")


def main(recipe: str, out: str, overrides: list[str]) -> None:
    root = Path(out)
    header(f"benchmarks/e2e_loss_pair.py {recipe} {out} {' '.join(overrides)}", 1)
    procs = {}
    for loss in LOSSES:
        cmd = [
            sys.executable, "-m", "fastslow", "run", recipe, *overrides,
            f"sac.loss={loss}", "run.threads=1", "logging.progress=false",
            f"logging.root_dir={root / loss}",
        ]  # fmt: skip
        print(f"# {' '.join(cmd[2:])}")
        procs[loss] = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    for loss, proc in procs.items():
        _, err = proc.communicate()
        if proc.returncode:
            raise SystemExit(f"{loss}: exit {proc.returncode}\n{err.decode()[-2000:]}")
    print(f"# ended {datetime.now(UTC):%Y-%m-%d %H:%M} UTC")
    profiles = {}
    for loss in LOSSES:
        (run_dir,) = [p.parent for p in (root / loss).rglob("run.json")]
        profiles[loss] = prof = profile(run_dir)
        parts = ", ".join(
            f"{k} {v:.1f} s ({prof['shares'][k]:.0%})" for k, v in prof["seconds"].items()
        )
        print(f"sac.loss={loss}: wall {prof['wall_s']:.1f} s, {prof['steps']} steps; {parts}")
    fast, ref = (profiles[k]["seconds"]["sac_updates"] for k in LOSSES)
    print(f"SAC-update seconds, torchrl / fast: {ref:.1f} / {fast:.1f} = {ref / fast:.2f}")
    walls = [profiles[k]["wall_s"] for k in LOSSES]
    print(
        f"wall clock, torchrl / fast: {walls[1]:.1f} / {walls[0]:.1f} = {walls[1] / walls[0]:.2f}"
    )


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3:])
