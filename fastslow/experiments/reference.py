"""A peer's learning curve drawn beside ours: ``fastslow plot --figure 5 --reference CSV``.

A reference is a CSV of evaluations made outside this library (e.g.
``benchmarks/sb3_curve.py``'s Stable-Baselines3 SAC): one row per evaluation with at
least the columns ``label`` (the curve's name), ``seed``, ``step`` and ``eval_return``.
Each label becomes one dashed curve — the mean over seeds at the steps every seed
evaluated, ± 2σ shaded, like ours — and one row of the figure's table, scored as Fig. 5
scores runs (``early``: the mean of the evaluations in the first 30 % of its steps —
of the label's last evaluated step, its budget —; ``final``: the mean of its last
three), so the peer sits in the same table as ours. The scores read the evaluations
there are: a peer evaluated on another grid than ours (e.g. without our evaluation after
the first episode) is scored on its own grid.
"""

from __future__ import annotations

import csv
import math
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fastslow.experiments.stats import aggregate

__all__ = ["ReferenceCurve", "ReferenceError", "read_reference"]

COLUMNS = ("label", "seed", "step", "eval_return")


class ReferenceError(ValueError):
    """A reference CSV that cannot be read as learning curves."""


@dataclass(frozen=True)
class ReferenceCurve:
    """One peer's evaluations: ``returns[seed]`` at ``steps[seed]``, in step order.

    Examples:
        >>> c = ReferenceCurve("peer", {0: [0, 10], 1: [0, 10]}, {0: [1.0, 3.0], 1: [3.0, 5.0]})
        >>> [x.tolist() for x in c.band()]
        [[0.0, 10.0], [2.0, 4.0], [1.4142135623730951, 1.4142135623730951]]
        >>> c.row(gravity=9.81)["final"]["cell"]
        '3.0 [2.0, 4.0]'
    """

    label: str
    steps: dict[int, list[int]]
    returns: dict[int, list[float]]

    def band(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Steps common to all seeds, the mean over seeds there and the std (ddof 1)."""
        common = sorted(set.intersection(*(set(s) for s in self.steps.values())))
        ys = np.array(
            [[dict(zip(self.steps[k], self.returns[k], strict=True))[s] for s in common]
             for k in sorted(self.steps)]
        )  # fmt: skip
        std = ys.std(0, ddof=1) if len(ys) > 1 else np.zeros(len(common))
        return np.array(common, dtype=float), ys.mean(0), std

    def row(self, gravity: float) -> dict[str, Any]:
        """The figure table's row: Fig. 5's ``early`` and ``final`` over seeds."""
        budget = max(max(v) for v in self.steps.values())  # the label's last step: its budget
        early, final = [], []
        for k in sorted(self.steps):
            x, y = np.array(self.steps[k]), np.array(self.returns[k])
            if (x <= 0.3 * budget).any():
                early.append(float(y[x <= 0.3 * budget].mean()))
            final.append(float(y[-3:].mean()))
        row: dict[str, Any] = {"agent": self.label, "gravity": gravity, "seeds": len(self.steps)}
        for key, vals in (("early", early), ("final", final)):
            if vals:  # like the runs' table: a score no seed has is left out ("—")
                a = aggregate(vals)
                row[key] = {"iqm": a.iqm, "low": a.low, "high": a.high, "cell": a.cell()}
        return row


def _number(path: Path, line: int, row: dict[str, str | None], column: str) -> float:
    text = row.get(column)
    try:
        value = float(text)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        value = math.nan
    if not math.isfinite(value):
        raise ReferenceError(f"{path}:{line}: column {column!r} = {text!r}: expected a number")
    return value


def _whole(path: Path, line: int, row: dict[str, str | None], column: str) -> int:
    value = _number(path, line, row, column)
    if value != int(value):
        raise ReferenceError(
            f"{path}:{line}: column {column!r} = {row[column]!r}: expected a whole number"
        )
    return int(value)


def read_reference(path: str | Path) -> list[ReferenceCurve]:
    """Read a reference CSV into one curve per label (in the file's order).

    Raises:
        ReferenceError: If the file is missing, lacks a column, holds a non-number (or a
            non-whole seed or step), a label/seed evaluates the same step twice, or a
            label's seeds share no step.
    """
    path = Path(path)
    if not path.is_file():
        raise ReferenceError(f"{path}: no such reference file")
    with path.open(newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        missing = [c for c in COLUMNS if c not in (reader.fieldnames or [])]
        if missing:
            raise ReferenceError(
                f"{path}: reference CSV lacks column(s) {missing}; "
                f"expected at least {list(COLUMNS)}"
            )
        points: dict[str, dict[int, dict[int, float]]] = defaultdict(lambda: defaultdict(dict))
        for line, r in enumerate(reader, start=2):
            seed, step = (_whole(path, line, r, c) for c in ("seed", "step"))
            value = _number(path, line, r, "eval_return")
            if step in points[r["label"]][seed]:
                raise ReferenceError(
                    f"{path}:{line}: {r['label']!r} seed {seed} has step {step} twice"
                )
            points[r["label"]][seed][step] = value
    if not points:
        raise ReferenceError(f"{path}: no rows")
    curves = []
    for label, seeds in points.items():
        steps = {k: sorted(v) for k, v in seeds.items()}
        if not set.intersection(*(set(v) for v in steps.values())):
            raise ReferenceError(f"{path}: the seeds of {label!r} share no evaluation step")
        curves.append(
            ReferenceCurve(label, steps, {k: [seeds[k][s] for s in steps[k]] for k in steps})
        )
    return curves
