"""The residual-bias detector's CUSUM settings against every logged HalfCheetah run at once.

    python benchmarks/bias_grid.py [--sac50k RUN_DIR] [--scratch RUN_DIR] \
        [--continued PRETRAIN_DIR:RUN_DIR ...] [--warm RUN_DIR ...] [--null EPISODES] \
        [--grid DRIFT,CLIP,THRESHOLD ...] [--no-warm]

:class:`~fastslow.switching.BiasDetector` decides from each episode's gated mean residual
and gated share, which the ``evidence`` watcher logs, so one setting of its CUSUM
(``drift``, ``clip``, ``min_threshold``) can be replayed on every run already made. For
each setting of :data:`GRID` this prints, on one line each:

- **scratch**: false alarms in the 25,000 stationary steps of a pretraining from scratch,
  SAC learning (seed 2 from ``docs/results/data/evidence_cpu.csv``, and each
  ``--scratch`` run, e.g. seed 3's pretraining, which watched live);
- **continued**: the delay of a change when the detector has watched the pretraining and
  keeps watching (``switching.continue_detectors``): seed 2's three continuations in the
  evidence CSV, and each ``--continued PRETRAIN:RUN`` pair;
- **warm**: the delay when a run from the pretraining warm-starts the detector on its
  held-out rows (:mod:`fastslow.switching.warm`, exactly as
  ``benchmarks/bias_warm_offline.py`` replays it): the Fig. 6 SAC runs of the evidence
  CSV and each ``--warm`` run directory (Fig. 7 SAC runs);
- **warm stationary**: false alarms of the warm-started detector over a run with no
  change (``--sac50k``, the pretraining continued at g = 9.81);
- **null**: false alarms per 30,000 steps (120 episodes of 250) on ``--null`` episodes
  of independent standard-normal 18-dimensional episode means, every episode known: the
  rate the setting would have if the reference described live episodes exactly.

A delay is in real steps after the change (250 = the first episode after it); "miss"
where no alarm came within the run's 5,000 steps after it. ``--grid`` replaces
:data:`GRID`; ``--no-warm`` leaves out the warm-started runs (they load each seed's
kept pretraining: minutes). The report is the whole grid: no setting is picked here.
"""

from __future__ import annotations

import csv
import json
import random
import sys
from collections import defaultdict
from pathlib import Path

from bias_warm_offline import _from_run

from fastslow.config import load_config
from fastslow.experiments.build import build_agent
from fastslow.experiments.loop import RealEnvs
from fastslow.experiments.pretrained import init_parts, load_pretrained
from fastslow.switching import BiasDetector, warm_start

EVIDENCE = Path("docs/results/data/evidence_cpu.csv")
RECIPE = "recipes/paper/fig7_sac_cpu.yaml"
CHANGE = 30000
#: (drift, clip, min_threshold): the default first; then settings where two saturated
#: episodes cross the threshold and one does not (clip - drift between 5 and 10).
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


def _csv_runs() -> dict[str, list[dict]]:
    runs: dict[str, list[dict]] = defaultdict(list)
    with EVIDENCE.open(newline="", encoding="utf-8") as f:
        for r in csv.DictReader(f):
            runs[r["run"]].append(r)
    return {k: sorted(v, key=lambda r: int(r["step"])) for k, v in runs.items()}


def _run_rows(run: Path, after: int = 0) -> list[dict]:
    """A run's evidence rows as the CSV spells them (``rg<d>``, ``gated``, ``step``)."""
    rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines() if x]
    return [
        {k.removeprefix("watch/evidence/"): v for k, v in r.items()} | {"step": r["step"]}
        for r in rows
        if r["step"] > after and "watch/evidence/gated" in r
    ]


def _feed(det: BiasDetector, rows: list[dict]) -> list[int]:
    dims = sorted(int(k[2:]) for k in rows[0] if k.startswith("rg") and k[2:].isdigit())
    alarms = []
    for r in rows:
        if det.update([float(r[f"rg{d}"]) for d in dims], float(r["gated"])):
            alarms.append(int(r["step"]))
    return alarms


def _delay(alarms: list[int]) -> str:
    after = [a - CHANGE for a in alarms if a > CHANGE]
    return str(after[0]) if after else "miss"  # the runs end 5,000 steps after the change


class _Warm:
    """Each seed's restored model and held-out rows, loaded once."""

    def __init__(self) -> None:
        self.cache: dict[int, tuple] = {}

    def detector(self, seed: int, kwargs: dict) -> BiasDetector:
        if seed not in self.cache:
            cfg = load_config(RECIPE, [f"run.seed={seed}", "run.threads=1"])
            agent = build_agent(cfg, RealEnvs.make(cfg))
            parts = {k: v for k, v in agent.parts().items() if k not in ("envs", "log")}
            init_parts(parts, load_pretrained(cfg.run.init_from, seed))
            self.cache[seed] = (agent.fitted_model(), agent.held_out_real())
        model, rows = self.cache[seed]
        det = BiasDetector(model, **kwargs)
        warm_start(det, rows, 250)
        return det


def _null_alarms(kwargs: dict, episodes: int, dims: int = 18) -> int:
    rng = random.Random(0)
    det, alarms = BiasDetector(**kwargs), 0
    for _ in range(episodes):
        alarms += det.update([rng.gauss(0.0, 1.0) for _ in range(dims)], 1.0)
    return alarms


OPTIONS = ("--sac50k", "--scratch", "--continued", "--warm", "--null", "--grid", "--no-warm")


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
    for k in ("--sac50k", "--null"):
        if k in opts and len(opts[k]) != 1:
            raise SystemExit(f"{k} takes one value, got {opts[k]}")
    for k in ("--grid", "--scratch", "--continued", "--warm"):
        if k in opts and not opts[k]:
            raise SystemExit(f"{k} needs at least one value")
    return opts


def _grid(values: list[str] | None) -> list[tuple[float, float, float]]:
    if values is None:
        return GRID
    out = []
    for g in values:
        parts = g.split(",")
        try:
            drift, clip, threshold = (float(x) for x in parts)
        except ValueError:
            raise SystemExit(f"--grid takes DRIFT,CLIP,THRESHOLD triples, got {g!r}") from None
        out.append((drift, clip, threshold))
    return out


def _seed(run: Path) -> int:
    return load_config(run / "config.yaml").run.seed


def main() -> None:
    opts = _options(sys.argv[1:])
    no_warm = "--no-warm" in opts
    if no_warm and ("--warm" in opts or "--sac50k" in opts):
        raise SystemExit("--no-warm leaves out warm starts: drop --warm and --sac50k with it")
    grid = _grid(opts.get("--grid"))
    try:
        null_episodes = int(opts.get("--null", ["12000"])[0])
    except ValueError:
        raise SystemExit(f"--null takes a number of episodes, got {opts['--null'][0]!r}") from None
    if null_episodes < 1:
        raise SystemExit(f"--null takes a positive number of episodes, got {null_episodes}")
    for d in [*opts.get("--scratch", []), *opts.get("--warm", []), *opts.get("--sac50k", [])]:
        if not (Path(d) / "metrics.jsonl").is_file():
            raise SystemExit(f"{d}: not a run directory (no metrics.jsonl)")
    csv_runs = _csv_runs()
    scratch = {"csv s2": csv_runs["fig5_sac_cpu/s2"]}
    scratch |= {Path(d).name: _run_rows(Path(d)) for d in opts.get("--scratch", [])}
    continued = {  # the CSV's runs that carry their pretraining's episodes before theirs
        name.replace("_sac_cpu/gravity=", " g="): rows
        for name, rows in csv_runs.items()
        if rows[0]["shift"] != "none" and int(rows[0]["step"]) <= CHANGE
    }
    for pair in opts.get("--continued", []):
        if pair.count(":") != 1:
            raise SystemExit(f"--continued takes PRETRAIN_DIR:RUN_DIR, got {pair!r}")
        pre, run = (Path(p) for p in pair.split(":"))
        continued[f"{run.parent.name}/{run.name}"] = _run_rows(pre) + _run_rows(run, CHANGE)
    warm_runs = {  # every run that starts at the change from a kept pretraining
        name: [r for r in rows if int(r["step"]) > CHANGE]
        for name, rows in csv_runs.items()
        if rows[0]["shift"] != "none" and not no_warm
    }
    for d in opts.get("--warm", []):
        name = f"{Path(d).parent.name}/{Path(d).name}"
        if name in warm_runs:  # the run directory has every row; the CSV's may be fewer
            print(f"# {name}: from its run directory instead of the evidence CSV")
        warm_runs[name] = _from_run(Path(d))
    empty = [n for n, rows in {**scratch, **continued, **warm_runs}.items() if not rows]
    if empty:
        raise SystemExit(f"no evidence rows (switching.watch: [evidence]) in {empty}")
    sac50k = Path(opts["--sac50k"][0]) if "--sac50k" in opts else None
    stationary = _run_rows(sac50k, CHANGE) if sac50k else []
    warm = _Warm()
    print(f"# scratch: {', '.join(scratch)}; continued: {', '.join(continued)}")
    print(f"# warm, in this order: {', '.join(warm_runs) or '-'}")
    print(f"# warm stationary: {len(stationary)} episodes after the warm start")
    print(f"# null: {null_episodes} i.i.d. episodes; a rate per 30,000 steps (120 episodes)")
    for drift, clip, threshold in grid:
        kw = {"drift": drift, "clip": clip, "min_threshold": threshold}
        fa = [len(_feed(BiasDetector(**kw), rows)) for rows in scratch.values()]
        cont = []
        for rows in continued.values():
            alarms = _feed(BiasDetector(**kw), rows)
            early = [a for a in alarms if a <= CHANGE]
            cont.append(_delay(alarms) + (f"(+{len(early)} FA)" if early else ""))
        delays = []
        for rows in warm_runs.values():
            delays.append(_delay(_feed(warm.detector(int(rows[0]["seed"]), kw), rows)))
        within = sum(d != "miss" and int(d) <= 500 for d in delays)
        missed = sum(d == "miss" for d in delays)
        st = len(_feed(warm.detector(_seed(sac50k), kw), stationary)) if sac50k else "-"
        null = _null_alarms(kw, null_episodes)
        print(
            f"drift {drift:g} clip {clip:g} threshold {threshold:g} | scratch FA {fa} | "
            f"continued {cont} | warm <=500: {within}/{len(delays)}, missed {missed}, "
            f"{delays} | warm stationary FA {st} | null FA/30k {null * 120 / null_episodes:.2f}"
            f" ({null} alarms)"
        )
        sys.stdout.flush()


if __name__ == "__main__":
    main()
