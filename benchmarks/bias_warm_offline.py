"""Replay the warm-started residual-bias detector on logged post-change evidence.

    python benchmarks/bias_warm_offline.py [--evidence docs/results/data/evidence_cpu.csv] \
        [RUN_DIR ...] [KEY=VALUE ...]

A run from a kept pretraining (``run.init_from``) warm-starts its detectors on the
held-out rows of the pretraining's ``D_real`` (:mod:`fastslow.switching.warm`), and
:class:`~fastslow.switching.BiasDetector` then decides from each episode's gated mean
residual and gated share only — which the ``evidence`` watcher logs. So the detector of
such a run can be replayed exactly, offline, on runs made before the warm start existed:
per seed, the packaged pretraining (``docs/results/pretrained/fig5_sac_cpu-s<seed>.pt``,
through ``recipes/paper/fig7_sac_cpu.yaml``'s ``run.init_from``) is loaded, the detector
is warm-started on it with the restored model, then fed the run's post-change episodes
(from ``--evidence``, the ``benchmarks/detector_table.py --evidence`` CSV, and from the
metrics of any ``RUN_DIR`` given). ``KEY=VALUE`` sets detector arguments (e.g.
``min_threshold=6``). Prints one line per run: warm transitions, the change's delay and
alarms, and the standardised first post-change episode's largest component.
"""

from __future__ import annotations

import copy
import csv
import json
import sys
from collections import defaultdict
from pathlib import Path

from fastslow.config import load_config
from fastslow.experiments.build import build_agent
from fastslow.experiments.loop import RealEnvs
from fastslow.experiments.pretrained import init_parts, load_pretrained
from fastslow.switching import BiasDetector, warm_start

RECIPE = "recipes/paper/fig7_sac_cpu.yaml"


def warm_detector(seed: int, kwargs: dict) -> tuple[BiasDetector, int]:
    """A bias detector warm-started on seed ``seed``'s kept pretraining."""
    cfg = load_config(RECIPE, [f"run.seed={seed}", "run.threads=1"])
    pre = load_pretrained(cfg.run.init_from, seed)
    agent = build_agent(cfg, RealEnvs.make(cfg))
    parts = {k: v for k, v in agent.parts().items() if k not in ("envs", "log")}
    init_parts(parts, pre)
    det = BiasDetector(agent.fitted_model(), **kwargs)
    n = warm_start(det, agent.held_out_real(), cfg.env.max_episode_steps).transitions
    return det, n


def _from_csv(path: Path) -> dict[str, list[dict]]:
    runs: dict[str, list[dict]] = defaultdict(list)
    with path.open(newline="", encoding="utf-8") as f:
        for r in csv.DictReader(f):
            if r["shift"] not in ("", "none") and int(r["step"]) > 30000:
                runs[r["run"]].append(r)
    return runs


def _from_run(run: Path) -> list[dict]:
    rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines() if x]
    out = []
    for r in rows:
        if r["step"] > 30000 and "watch/evidence/gated" in r:
            out.append(
                {k.removeprefix("watch/evidence/"): v for k, v in r.items()}
                | {"step": r["step"], "seed": load_config(run / "config.yaml").run.seed}
            )
    return out


def main() -> None:
    args = sys.argv[1:]
    evidence = Path("docs/results/data/evidence_cpu.csv")
    if "--evidence" in args:
        i = args.index("--evidence")
        evidence, args = Path(args[i + 1]), args[:i] + args[i + 2 :]
    dirs = [Path(a) for a in args if Path(a).is_dir()]
    kwargs: dict = {k: float(v) for k, v in (a.split("=", 1) for a in args if "=" in a
                                             and not Path(a).is_dir())}  # fmt: skip
    for k in ("calibration_episodes", "lag"):
        if k in kwargs:
            kwargs[k] = int(kwargs[k])
    runs = _from_csv(evidence) if evidence.is_file() else {}
    for d in dirs:
        runs[f"{d.parent.name}/{d.name}"] = _from_run(d)
    warmed: dict[int, tuple[BiasDetector, int]] = {}
    for name, eps in sorted(runs.items()):
        seed = int(eps[0]["seed"])
        if seed not in warmed:
            warmed[seed] = warm_detector(seed, kwargs)
        det, n = copy.deepcopy(warmed[seed][0]), warmed[seed][1]
        reference = det.envs[0].history[: det.calibration_episodes]
        alarms, first_z = [], None
        for r in sorted(eps, key=lambda r: int(r["step"])):
            m = [float(r[f"rg{d}"]) for d in range(len(reference[0]))]
            if first_z is None:
                first_z = max(abs(v) for v in det._standardised(reference, m))
            if det.update(m, float(r["gated"])):
                alarms.append(int(r["step"]))
        delay = alarms[0] - 30000 if alarms else None
        print(
            f"{name}: warm {n}, delay {delay}, alarms {alarms[:4]}, "
            f"first episode max |z| {first_z:.1f}, threshold {det.envs[0].threshold:.1f}"
        )


if __name__ == "__main__":
    main()
