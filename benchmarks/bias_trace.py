"""Trace the residual-bias detector episode by episode on logged runs.

    python benchmarks/bias_trace.py PRETRAIN_RUN [CONTINUATION_RUN] [KEY=VALUE ...]

Replays :class:`~fastslow.switching.BiasDetector` (its defaults, or ``KEY=VALUE``
settings, e.g. ``drift=1 clip=5``) on the ``evidence`` watcher's rows of a pretraining
run and, optionally, of one run continued from its end (its rows after the pretraining's
last step), as a detector that kept watching would see them. Prints one line per scored
episode: its last real step, ``A`` where the detector raised a change, the largest CUSUM
after it (before an alarm resets it) and the episode's two largest standardised
components ``(dimension, z)`` — or ``-``, why (``skipped``: fewer than ``min_share`` of
its transitions known; ``calibrating``) and the gated share. Ends with the largest
|z| of the stationary episodes (up to the continuation's first step) and of the first
three episodes after it (``-`` where it was calibrating again after an alarm).
"""

from __future__ import annotations

import inspect
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from fastslow.switching import BiasDetector


class _Traced(BiasDetector):
    """Remembers the standardised vector of the episode it scored last, and its CUSUM."""

    last: list[float] | None = None
    crossed: float = 0.0

    def _standardised(self, reference: list[list[float]], m: Sequence[float]) -> list[float]:
        self.last = super()._standardised(reference, m)
        return self.last

    def _step_cusum(self, up: list[float], down: list[float], u: list[float]) -> None:
        super()._step_cusum(up, down, u)
        self.crossed = max([*up, *down], default=0.0)  # before an alarm resets them


def _rows(run: Path, after: int = 0) -> list[dict]:
    rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines() if x]
    return [r for r in rows if r["step"] > after and "watch/evidence/gated" in r]


def main() -> None:
    args = sys.argv[1:]
    params = set(inspect.signature(BiasDetector).parameters) - {"model", "gate"}
    settings = [a for a in args if a.split("=", 1)[0] in params]
    runs = [Path(a) for a in args if a not in settings]
    if not runs or len(runs) > 2:
        raise SystemExit("usage: bias_trace.py PRETRAIN_RUN [CONTINUATION_RUN] [KEY=VALUE ...]")
    if missing := [str(r) for r in runs if not (r / "metrics.jsonl").is_file()]:
        raise SystemExit(f"not a run directory nor a setting ({sorted(params)}): {missing}")
    try:
        kwargs = {k: float(v) for k, v in (a.split("=", 1) for a in settings)}
    except ValueError as exc:
        raise SystemExit(f"settings are KEY=NUMBER ({exc})") from None
    for k in ("calibration_episodes", "lag"):
        if k in kwargs:
            kwargs[k] = int(kwargs[k])
    pre = _rows(runs[0])
    split = pre[-1]["step"] if pre else 0
    seq = pre + (_rows(runs[1], split) if len(runs) == 2 else [])
    det = _Traced(**kwargs)  # type: ignore[arg-type]
    stationary = 0.0
    after: list[float | str] = []
    for r in seq:
        dims = sorted(int(k.rsplit("rg", 1)[1]) for k in r if k.startswith("watch/evidence/rg"))
        det.last = None
        share = r["watch/evidence/gated"]
        alarm = det.update([r[f"watch/evidence/rg{d}"] for d in dims], share)
        flag = "A" if alarm else " "
        if det.last is None:  # skipped (too few known transitions) or calibrating
            why = "skipped" if share < det.min_share else "calibrating"
            print(r["step"], flag, "-", why, round(share, 2))
            if r["step"] > split and len(after) < 3:
                after.append("-")
            continue
        u = det.last
        top = sorted(range(len(u)), key=lambda d: -abs(u[d]))[:2]
        print(r["step"], flag, round(det.crossed, 1), [(d, round(u[d], 1)) for d in top])
        z = max(abs(v) for v in u)
        if r["step"] <= split:
            stationary = max(stationary, z)
        elif len(after) < 3:
            after.append(round(z, 1))
    print(f"# largest |z|: stationary {stationary:.1f} (to step {split}); after it {after}")


if __name__ == "__main__":
    main()
