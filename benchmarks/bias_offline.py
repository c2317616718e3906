"""Replay the residual-bias detector on the evidence runs logged (``switching.watch: [evidence]``).

    python benchmarks/bias_offline.py PRETRAIN_RUN [CONTINUATION_RUN ...] [KEY=VALUE ...] \
        [--append docs/results/data/detector.csv]
    python benchmarks/bias_offline.py --evidence docs/results/data/evidence_cpu.csv \
        --change 30000 RUN_NAME [RUN_NAME ...] [KEY=VALUE ...]

:class:`~fastslow.switching.BiasDetector` decides from each episode's novelty-gated mean
residual and gated share only, which the ``evidence`` watcher logs
(``watch/evidence/rg<d>``, ``watch/evidence/gated``; its gate is the detector's default
1.0). So its alarms can be replayed on runs already made, as if it had watched them:
through the pretraining run from its first scored episode, then — for each continuation
started from that pretraining's end (``run.init_from``, e.g. the Fig. 6 SAC runs of the
same seed) — on through that run's episodes, the detector's state carried across the
boundary as a detector that kept watching would carry it. ``KEY=VALUE`` sets detector
arguments (e.g. ``drift=0.5``). Prints, per continuation, the alarms before the change
(false alarms, counted over the pretraining's and the run's stationary steps) and the
delay of the first alarm after it; ``--append CSV`` adds one row per continuation to a
``benchmarks/detector_table.py`` table (``detector`` = ``bias``, ``run`` naming both runs
and "replay").

``--evidence CSV`` replays from a committed evidence table instead of run directories
(``benchmarks/detector_table.py --evidence`` writes one; its continuation runs' rows
carry the pretraining's episodes before theirs): each ``RUN_NAME`` (the CSV's ``run``
column) is one sequence of episodes, a change at ``--change`` (a real step).
"""

from __future__ import annotations

import copy
import csv
import inspect
import json
import sys
from pathlib import Path

from fastslow.config import load_config
from fastslow.switching import BiasDetector


def _episodes(run: Path, after: int = 0) -> list[dict]:
    rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines() if x]
    return [r for r in rows if r["step"] > after and "watch/evidence/gated" in r]


def _feed(det: BiasDetector, episodes: list[dict]) -> list[int]:
    alarms = []
    for r in episodes:
        dims = sorted(
            int(k.rsplit("rg", 1)[1]) for k in r if k.startswith("watch/evidence/rg")
        )  # fmt: skip
        m = [r[f"watch/evidence/rg{d}"] for d in dims] if dims else [float("nan")]
        if det.update(m, r["watch/evidence/gated"]):
            alarms.append(r["step"])
    return alarms


def _replay_csv(evidence: Path, change: int, names: list[str], kwargs: dict) -> None:
    rows = list(csv.DictReader(evidence.open(encoding="utf-8")))
    dims = sorted(int(k[2:]) for k in rows[0] if k.startswith("rg"))
    for name in names:
        eps = sorted((r for r in rows if r["run"] == name), key=lambda r: int(r["step"]))
        if not eps:
            raise SystemExit(f"{evidence}: no rows with run = {name!r}")
        det, alarms = BiasDetector(**kwargs), []
        for r in eps:
            if det.update([float(r[f"rg{d}"]) for d in dims], float(r["gated"])):
                alarms.append(int(r["step"]))
        before = [a for a in alarms if a <= change]
        after = [a - change for a in alarms if a > change]
        print(
            f"{name}: {len(eps)} scored episodes {eps[0]['step']}-{eps[-1]['step']}; "
            f"false alarms {len(before)} {before}; delay {after[0] if after else None} "
            f"(alarms {alarms})"
        )


def main() -> None:
    args = sys.argv[1:]  # run directories (they may hold "=", e.g. gravity=6.81-s2)
    flags: dict[str, str] = {}
    for flag in ("--evidence", "--change", "--append"):
        if flag in args:
            i = args.index(flag)
            if i + 1 >= len(args):
                raise SystemExit(f"{flag} needs a value")
            flags[flag], args = args[i + 1], args[:i] + args[i + 2 :]
    evidence = Path(flags["--evidence"]) if "--evidence" in flags else None
    append = Path(flags["--append"]) if "--append" in flags else None
    try:
        change = int(flags["--change"]) if "--change" in flags else None
    except ValueError:
        raise SystemExit(f"--change: a real step (an integer), got {flags['--change']!r}") from None
    params = set(inspect.signature(BiasDetector).parameters) - {"model"}
    settings = [a for a in args if a.split("=", 1)[0] in params]
    try:
        kwargs = {k: float(v) for k, v in (a.split("=", 1) for a in settings)}
    except ValueError as exc:
        raise SystemExit(f"detector settings are KEY=NUMBER ({exc})") from None
    rest = [a for a in args if a not in settings]
    paths = [Path(a) for a in rest]
    if evidence is None and (missing := [str(p) for p in paths if not p.is_dir()]):
        raise SystemExit(
            f"not a run directory nor a detector setting ({sorted(params)}): {missing}"
        )
    if "gate" in kwargs:  # the evidence watcher's gated means were taken at 1.0
        raise SystemExit("gate cannot be replayed: watch/evidence/rg<d> were gated at 1.0")
    for k in ("calibration_episodes", "lag"):
        if k in kwargs:
            kwargs[k] = int(kwargs[k])
    if evidence is not None:
        names = rest
        _replay_csv(evidence, 30000 if change is None else change, names, kwargs)
        return
    pre, runs = paths[0], paths[1:]
    det = BiasDetector(**kwargs)  # type: ignore[arg-type]
    pre_eps = _episodes(pre)
    pre_alarms = _feed(det, pre_eps)
    episode = load_config(pre / "config.yaml").env.max_episode_steps
    first = pre_eps[0]["step"] - episode if pre_eps else 0  # the first scored episode's start
    end = pre_eps[-1]["step"] if pre_eps else 0
    print(f"{pre}: {len(pre_eps)} scored episodes {first}-{end}, alarms {pre_alarms}")
    for run in runs:
        cfg = load_config(run / "config.yaml")
        start = json.loads((run / "run.json").read_text())["init_from"]["step"]
        change = next((s.at_step for s in cfg.env.shifts if s.at_step >= start), None)
        d = copy.deepcopy(det)
        eps = _episodes(run, after=start)
        alarms = _feed(d, eps)
        last = eps[-1]["step"] if eps else start
        before = [a for a in alarms if change is None or a <= change]
        after = [a for a in alarms if change is not None and a > change]
        delay = after[0] - change if after and change is not None else None
        stationary = end - first + (change if change is not None else last) - start
        if append is not None:
            status = json.loads((run / "run.json").read_text())
            shift = "none" if change is None else ",".join(
                f"{k.removesuffix('_scale')}={v:g}"
                for k, v in next(x for x in cfg.env.shifts if x.at_step == change).changes().items()
            )  # fmt: skip
            with append.open("a", newline="", encoding="utf-8") as f:
                csv.writer(f).writerow([
                    "bias", shift, cfg.run.seed, "" if delay is None else delay,
                    len(pre_alarms) + len(before), stationary, "" if change is None else change,
                    first, last, f"{pre.parent.name}/{pre.name} + {run.parent.name}/{run.name} "
                    "(replay)", (status.get("source") or {}).get("commit", ""),
                ])  # fmt: skip
        print(
            f"{run.name}: change at {change}; false alarms {len(pre_alarms) + len(before)} "
            f"in {stationary} stationary steps; delay {delay} "
            f"(alarms {alarms})"
        )


if __name__ == "__main__":
    main()
