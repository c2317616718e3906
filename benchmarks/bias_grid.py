"""The residual-bias detector's CUSUM settings against every logged HalfCheetah run at once.

    python benchmarks/bias_grid.py [--evidence CSV] [--grid DRIFT,CLIP,THRESHOLD ...] \
        [--null EPISODES] [--no-warm]

:class:`~fastslow.switching.BiasDetector` decides from each episode's gated mean residual
and gated share, which the ``evidence`` watcher logs, so one setting of its CUSUM
(``drift``, ``clip``, ``min_threshold``) can be replayed on every run already made. The
runs come from the committed evidence table (``docs/results/data/evidence_cpu.csv``,
written by ``benchmarks/detector_table.py --evidence``, which carries a pretraining's
episodes into the rows of each run continued from it, with each run's ``change_step``
and ``start_step``; add new runs with it first; rows from before those columns are of
the protocol of then: a change at 30,000, a run from the kept pretraining starting
there). Each run is sorted by what its rows hold:

- **scratch**: no change, a run from scratch (SAC learning); its false alarms;
- **continued**: a change, rows from before it: the detector watched from the first
  episode of the run, or of the pretraining it continues (``switching.continue_detectors``);
  the delay, and false alarms before the change;
- **warm**: every run from a kept pretraining with a change, from its first row after its
  start: the detector warm-started on the held-out rows of the seed's kept pretraining
  (:mod:`fastslow.switching.warm`, exactly as ``benchmarks/bias_warm_offline.py`` replays
  it); the delay. Only runs that start where the kept pretraining ends
  (:data:`KEPT_STEPS`): a run started from another checkpoint (the from-scratch shift
  runs of ``detector_shift_cpu.yaml`` start at 15,000 from their own first stage) has
  no committed model to warm-start on, and is replayed continued only (one without rows
  before its change is an error). The test is on the start step: every run of the table
  that starts at 30,000 starts from the kept pretraining;
- **continued stationary**: no change, a run from a pretraining whose evidence it
  carries: its false alarms, the detector watching throughout;
- **warm stationary**: no change, a run from a kept pretraining without that pretraining's
  evidence (``recipes/paper/sac50k_cpu.yaml``): the warm-started detector's false alarms;
- **null**: ``--null`` episodes (12,000) of independent standard-normal 18-dimensional
  episode means, every episode known: the rate the setting would have if the reference
  described live episodes exactly, per 30,000 steps (120 episodes of 250), and the count.

For each setting of :data:`GRID` (or ``--grid``) it prints one line. A delay is in real
steps after the run's change (250 = the first episode after it); "miss" where no alarm
came within the run. ``--no-warm`` leaves out the two
warm-started groups (they load each seed's kept pretraining: minutes). The report is the
whole grid: no setting is picked here.
"""

from __future__ import annotations

import csv
import random
import sys
from collections import defaultdict
from pathlib import Path

from fastslow.config import load_config
from fastslow.experiments.build import build_agent
from fastslow.experiments.loop import RealEnvs
from fastslow.experiments.pretrained import init_parts, load_pretrained
from fastslow.switching import BiasDetector, warm_start

EVIDENCE = Path("docs/results/data/evidence_cpu.csv")
RECIPE = "recipes/paper/fig7_sac_cpu.yaml"
CHANGE = 30000
#: Real steps of the kept pretraining (``docs/results/pretrained/*.json``, ``steps``):
#: where a run from it starts.
KEPT_STEPS = 30000
#: (drift, clip, min_threshold): the default of before first; then settings where two
#: saturated episodes cross the threshold and one does not (clip - drift between 5 and 10).
GRID: list[tuple[float, float, float]] = [
    (1.0, 5.0, 10.0),
    (1.0, 8.0, 10.0),
    (2.0, 8.0, 10.0),
    (2.0, 9.0, 10.0),
    (2.5, 9.5, 10.0),
    (3.0, 9.0, 10.0),
    (3.0, 10.0, 10.0),
    (4.0, 11.0, 10.0),
]
OPTIONS = ("--evidence", "--grid", "--null", "--no-warm")


def read_runs(path: Path) -> dict[str, list[dict]]:
    """The evidence table's rows by run, each run's rows in step order."""
    if not path.is_file():
        raise SystemExit(f"{path}: none (benchmarks/detector_table.py --evidence writes it)")
    runs: dict[str, list[dict]] = defaultdict(list)
    with path.open(newline="", encoding="utf-8") as f:
        for r in csv.DictReader(f):
            runs[r["run"]].append(r)
    return {k: sorted(v, key=lambda r: int(r["step"])) for k, v in runs.items()}


def _where(rows: list[dict]) -> tuple[int | None, int]:
    """A run's change step (``None``: no change) and start step, from its rows.

    Rows written before the table had these columns are from the protocol of then: a
    change at 30,000, the first real step of a run from the kept pretraining.
    """
    r = rows[0]
    change = int(r["change_step"]) if r.get("change_step") else None
    if change is None and r["shift"] != "none":
        change = CHANGE
    if r.get("start_step") not in (None, ""):
        return change, int(r["start_step"])
    return change, CHANGE if change is not None or int(r["step"]) > CHANGE else 0


def groups(runs: dict[str, list[dict]]) -> dict[str, dict[str, tuple[int | None, list[dict]]]]:
    """The runs sorted into the module docstring's groups, each as (change step, rows)."""
    out: dict[str, dict[str, tuple[int | None, list[dict]]]] = {
        g: {} for g in ("scratch", "continued", "warm", "continued stationary", "warm stationary")
    }
    for name, rows in runs.items():
        change, start = _where(rows)
        first = int(rows[0]["step"])
        if change is not None:
            if start != KEPT_STEPS and first > change:
                raise SystemExit(
                    f"{name}: a change at {change}, no rows before it, and a start at step "
                    f"{start}: a warm start is replayed only from the kept pretraining "
                    f"(step {KEPT_STEPS})"
                )
            if start == KEPT_STEPS:  # from a kept pretraining: a warm start is defined
                out["warm"][name] = (change, [r for r in rows if int(r["step"]) > start])
            if first <= change:
                out["continued"][name] = (change, rows)
        elif start == 0:
            out["scratch"][name] = (None, rows)
        elif first <= start:
            out["continued stationary"][name] = (None, rows)
        elif start == KEPT_STEPS:
            out["warm stationary"][name] = (None, rows)
        else:
            raise SystemExit(
                f"{name}: no change, starts at step {start} without the rows before it; "
                f"a warm start is replayed only from the kept pretraining (step {KEPT_STEPS})"
            )
    return out


def _feed(det: BiasDetector, rows: list[dict]) -> list[int]:
    dims = sorted(int(k[2:]) for k in rows[0] if k.startswith("rg") and k[2:].isdigit())
    alarms = []
    for r in rows:
        if det.update([float(r[f"rg{d}"]) for d in dims], float(r["gated"])):
            alarms.append(int(r["step"]))
    return alarms


def _delay(alarms: list[int], change: int) -> str:
    after = [a - change for a in alarms if a > change]
    return str(after[0]) if after else "miss"


class _Warm:
    """Each seed's restored model and held-out rows, loaded once."""

    def __init__(self) -> None:
        self.cache: dict[int, tuple] = {}

    def detector(
        self, seed: int, kwargs: dict, cls: type[BiasDetector] = BiasDetector
    ) -> BiasDetector:
        if seed not in self.cache:
            cfg = load_config(RECIPE, [f"run.seed={seed}", "run.threads=1"])
            agent = build_agent(cfg, RealEnvs.make(cfg))
            parts = {k: v for k, v in agent.parts().items() if k not in ("envs", "log")}
            init_parts(parts, load_pretrained(cfg.run.init_from, seed))
            self.cache[seed] = (agent.fitted_model(), agent.held_out_real())
        model, rows = self.cache[seed]
        det = cls(model, **kwargs)
        warm_start(det, rows, 250)
        return det


def _null_alarms(kwargs: dict, episodes: int, dims: int = 18) -> int:
    rng = random.Random(0)
    det, alarms = BiasDetector(**kwargs), 0
    for _ in range(episodes):
        alarms += det.update([rng.gauss(0.0, 1.0) for _ in range(dims)], 1.0)
    return alarms


def _options(args: list[str]) -> dict[str, list[str]]:
    """``--key value ...`` groups; an unknown or misplaced word is an error."""
    opts: dict[str, list[str]] = {}
    key = None
    for a in args:
        if a.startswith("--"):
            if a not in OPTIONS:
                raise SystemExit(f"unknown option {a!r}: one of {', '.join(OPTIONS)}")
            key = a
            opts.setdefault(key, [])
        elif key is None or key == "--no-warm":
            raise SystemExit(f"unexpected argument {a!r}: see the module docstring")
        else:
            opts[key].append(a)
    for k in ("--evidence", "--null"):
        if k in opts and len(opts[k]) != 1:
            raise SystemExit(f"{k} takes one value, got {opts[k]}")
    if "--grid" in opts and not opts["--grid"]:
        raise SystemExit("--grid needs at least one DRIFT,CLIP,THRESHOLD")
    return opts


def _grid(values: list[str] | None) -> list[tuple[float, float, float]]:
    if values is None:
        return GRID
    out = []
    for g in values:
        try:
            drift, clip, threshold = (float(x) for x in g.split(","))
        except ValueError:
            raise SystemExit(f"--grid takes DRIFT,CLIP,THRESHOLD triples, got {g!r}") from None
        out.append((drift, clip, threshold))
    return out


def main() -> None:
    opts = _options(sys.argv[1:])
    grid = _grid(opts.get("--grid"))
    try:
        null_episodes = int(opts.get("--null", ["12000"])[0])
    except ValueError:
        raise SystemExit(f"--null takes a number of episodes, got {opts['--null'][0]!r}") from None
    if null_episodes < 1:
        raise SystemExit(f"--null takes a positive number of episodes, got {null_episodes}")
    evidence = Path(opts.get("--evidence", [str(EVIDENCE)])[0])
    g = groups(read_runs(evidence))
    if "--no-warm" in opts:
        g["warm"], g["warm stationary"] = {}, {}
    print(f"# evidence: {evidence}")
    for name, runs in g.items():
        print(f"# {name}, in this order: {', '.join(runs) or '-'}")
    print(f"# null: {null_episodes} i.i.d. episodes; a rate per 30,000 steps (120 episodes)")
    warm = _Warm()
    for drift, clip, threshold in grid:
        kw = {"drift": drift, "clip": clip, "min_threshold": threshold}
        fa = [len(_feed(BiasDetector(**kw), rows)) for _, rows in g["scratch"].values()]
        cont = []
        for change, rows in g["continued"].values():
            alarms = _feed(BiasDetector(**kw), rows)
            early = [a for a in alarms if a <= change]
            cont.append(_delay(alarms, change) + (f"(+{len(early)} FA)" if early else ""))
        delays = [
            _delay(_feed(warm.detector(int(rows[0]["seed"]), kw), rows), change)
            for change, rows in g["warm"].values()
        ]
        within = sum(d != "miss" and int(d) <= 500 for d in delays)
        missed = sum(d == "miss" for d in delays)
        cst = [
            len(_feed(BiasDetector(**kw), rows)) for _, rows in g["continued stationary"].values()
        ]
        wst = [
            len(_feed(warm.detector(int(rows[0]["seed"]), kw), rows))
            for _, rows in g["warm stationary"].values()
        ]
        null = _null_alarms(kw, null_episodes)
        print(
            f"drift {drift:g} clip {clip:g} threshold {threshold:g} | scratch FA {fa} | "
            f"continued {cont} | warm <=500: {within}/{len(delays)}, missed {missed}, "
            f"{delays} | continued stationary FA {cst} | warm stationary FA {wst} | "
            f"null FA/30k {null * 120 / null_episodes:.2f} ({null} alarms)"
        )
        sys.stdout.flush()


if __name__ == "__main__":
    main()
