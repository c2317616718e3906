"""The re-scored persistence detector on the real transitions of the runs' checkpoints.

    python benchmarks/rescored_checkpoints.py [--runs DIR] [--seeds 8 9 ... 20] \
        [--shift-seeds 6 7 8 9]

:class:`~fastslow.switching.RescoredDetector` scores each decision's reference and pair
with one model, the one of the pair's start. It needs that model and the raw
transitions, which the logged evidence does not hold, but the run directories'
checkpoints do (``<runs>`` is not in the repository: this report needs them):

- each pretraining (``recipes/paper/fig5_sac_cpu.yaml``, from scratch, seed ``s``) keeps
  its checkpoints at 27,500 and 30,000 (``<runs>/fig5_sac_cpu/s<s>/checkpoints``): the
  model as refitted there (it scored the next episode live: ``bias_frozen_model.py``
  checks this) and ``D_real``;
- each Fig. 7 SAC run from it (``recipes/paper/fig7_sac_cpu.yaml``, gravity changed at
  30,000) keeps ``D_real`` at 35,000, the changed world's transitions among them.

For each seed the detector itself (at its defaults, ``--threshold`` to change them) is fed
the real transitions through its ``_step``, with the model it would have read:

- **null, fresh**: the model of 27,500 for the reference's episodes before 27,500 and the
  pair 27,500-28,000; its decision at 28,000 is the one a live detector makes there (the
  pair scored by the model of its start; the reference, the ``N`` episodes before, that
  model was fitted on);
- **null, stale**: the same model on to 30,000: the decisions at 28,250-30,000 score pairs
  1-8 episodes newer than their model (a live detector's is 0-1 on HalfCheetah), so these
  spread more than live ones do (after an alarm there, none for ``N + 2`` episodes);
- **change**: the model of 30,000 for the ``N`` episodes before 30,000 and 30,000-30,500 of
  the changed run: the decision at 30,500 is the live detector's on the change's first two
  episodes.

The statistic is compared with the fixed threshold (``--threshold``, the detector's floor
4): the adaptive part (``calibration_decisions``, ``margin``) needs a whole run's decisions.

``--live-seeds`` checks the replay against the live detector: for held-out seeds whose
pretraining and Fig. 7 runs had the detector watching (``--live-runs``, where the Fig. 7
run directories are; the reference length of each seed's own recipe), the statistic the
run logged at 30,500 (``watch/rescored/score``) beside the replay's on the same
transitions with the model of 30,000 (equal where the live copy of the pair's start is
that model, as the module docstring says it is).

``--shift-seeds`` adds body mass x1.5 and friction x0.5 at 30,000 (``fig7_sac_mass`` and
``fig7_sac_friction``; seeds 6-7's pretraining is the kept one in
``docs/results/pretrained``).

It also prints, per seed, two of the causes of the persistence detector's misses that the
re-scoring removes (the module docstring of :mod:`fastslow.switching.rescored`), in the
dimension the change at g = 6.81 moves most: the spread of the same 10 episodes before
30,000 as the pretraining logged them (``watch/evidence/rg<d>``, each scored by the model
of its own time, before the refit on it), as the model of 27,500 scores them (one model,
fitted on none of them) and as the model of 30,000 does (one model, fitted on them: the
detector's reference); and that change's second episode's gated mean as logged (scored
after the refit on the first) and as scored by the model of 30,000.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

import torch
from tensordict import TensorDictBase

from fastslow import keys
from fastslow.config import load_config
from fastslow.experiments.checkpoint import CheckpointStore
from fastslow.models import GaussianEnsemble
from fastslow.switching import RescoredDetector
from fastslow.switching.evidence import GATE, residual_evidence
from fastslow.switching.warm import _replay

EPISODE, CHANGE = 250, 30000
GRAVITIES = ("4.81", "6.81", "12.81", "14.81")


def model_at(ckpt: dict) -> GaussianEnsemble:
    """The checkpoint's dynamics model (HalfCheetah: 17 + 6 inputs)."""
    model = GaussianEnsemble(17, 6)
    model.load_state_dict(ckpt["parts"]["learner"]["model"])
    return model.eval()


def feed(det: RescoredDetector, rows: TensorDictBase) -> list[float]:
    """Feed ``rows``' 250-step episodes; each episode's decision's statistic (NaN: none)."""
    out = []
    for k in range(len(rows) // EPISODE):
        ep = rows[k * EPISODE : (k + 1) * EPISODE].clone()
        ep.set(keys.EPISODE, torch.zeros(EPISODE, dtype=torch.long))
        before = det.decisions
        _replay(det, ep)
        out.append(det.envs[0].last_decision if det.decisions > before else float("nan"))
    return out


def gated_means(model: GaussianEnsemble, rows: TensorDictBase) -> torch.Tensor:
    """One episode's novelty-gated mean residual per dimension."""
    r, nov = residual_evidence(
        model, rows["observation"], rows["action"], rows["next", "observation"],
        rows["next", "reward"],
    )  # fmt: skip
    return r[nov < GATE].double().mean(0)


def add_run_arguments(ap: argparse.ArgumentParser) -> None:
    """The run-directory arguments the checkpoint replays share (``--runs``, ``--seeds``
    and the sweep directories of the pretraining and the changes)."""
    ap.add_argument("--runs", type=Path, required=True)
    ap.add_argument("--seeds", type=int, nargs="+", required=True)
    ap.add_argument("--pretrain", default="fig5_sac_cpu")
    ap.add_argument("--gravity", default="fig7_sac_cpu")
    ap.add_argument("--mass", default="fig7_sac_mass")
    ap.add_argument("--friction", default="fig7_sac_friction")


def change_runs(args: argparse.Namespace, seed: int) -> list[tuple[str, Path]]:
    """``(shift, run directory)`` of the seed's changes at 30,000: four gravities, body
    mass x1.5, friction x0.5 (the layout of :func:`add_run_arguments`)."""
    runs = [(f"gravity={g}", args.runs / args.gravity / f"gravity={g}-s{seed}") for g in GRAVITIES]
    runs += [
        ("body_mass=1.5", args.runs / args.mass / f"s{seed}"),
        ("friction=0.5", args.runs / args.friction / f"s{seed}"),
    ]
    return runs


def logged(run: Path, key: str) -> dict[int, float]:
    """``step -> value`` of one logged metric of the run."""
    out = {}
    for line in (run / "metrics.jsonl").read_text().splitlines():
        r = json.loads(line)
        if key in r:
            out[r["step"]] = r[key]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=Path, default=Path("runs"))
    ap.add_argument("--seeds", type=int, nargs="+", default=list(range(8, 21)))
    ap.add_argument("--shift-seeds", type=int, nargs="*", default=[6, 7, 8, 9])
    ap.add_argument("--live-seeds", type=int, nargs="*", default=[])
    ap.add_argument("--live-runs", type=Path, default=None)
    ap.add_argument("--threshold", type=float, default=RescoredDetector().threshold)
    ap.add_argument(
        "--calibration-episodes", type=int, default=RescoredDetector().calibration_episodes
    )
    args = ap.parse_args()
    torch.set_num_threads(1)
    h, n = args.threshold, args.calibration_episodes

    def detector(model: GaussianEnsemble) -> RescoredDetector:
        # the statistic against the fixed threshold: the adaptive one (calibration_decisions,
        # margin) needs the decisions of a whole run, which the checkpoints do not hold
        return RescoredDetector(
            model, threshold=h, calibration_episodes=n, calibration_decisions=0, margin=0.0
        )

    print(
        f"# threshold {h:g}, reference {n} episodes; statistic of each decision "
        f"(flagged where > {h:g})"
    )
    print("# seed | null fresh | null stale (8 decisions) | change g=4.81 6.81 12.81 14.81")
    nulls, stale_all, flagged, changes = [], [], 0, 0
    for seed in args.seeds:
        pre = args.runs / "fig5_sac_cpu" / f"s{seed}" / "checkpoints"
        c27 = CheckpointStore.load(pre / "ckpt-000027500.pt")
        c30 = CheckpointStore.load(pre / "ckpt-000030000.pt")
        rows = c30["parts"]["learner"]["d_real"]["rows"]
        start = 28000 - (n + 2) * EPISODE  # the first decision: at 28,000
        stats = feed(detector(model_at(c27)), rows[start:30000])
        fresh, stale = stats[n + 1], stats[n + 2 :]
        nulls.append(fresh)
        stale_all += [v for v in stale if v == v]  # decided (after an alarm: 12 episodes none)
        cells = []
        for g in GRAVITIES:
            run = args.runs / "fig7_sac_cpu" / f"gravity={g}-s{seed}"
            buf = CheckpointStore.load(run / "checkpoints" / "ckpt-000035000.pt")
            buf = buf["parts"]["learner"]["d_real"]["rows"]
            v = feed(detector(model_at(c30)), buf[CHANGE - n * EPISODE : CHANGE + 2 * EPISODE])
            cells.append(f"{v[-1]:5.1f}")
            changes += 1
            flagged += v[-1] > h
        print(
            f"{seed:4d} | {fresh:4.1f} | {' '.join(f'{v:4.1f}' for v in stale)} | "
            + " ".join(cells)
        )
    print(
        f"\nnull fresh: largest {max(nulls):.1f} over {len(nulls)} seeds, above {h:g} in "
        f"{sum(v > h for v in nulls)}; null stale: largest {max(stale_all):.1f}, above in "
        f"{sum(v > h for v in stale_all)} of {len(stale_all)}; gravity changes flagged at "
        f"500 steps: {flagged} of {changes}"
    )
    if args.shift_seeds:
        print("\n# seed | body mass x1.5 | friction x0.5 (statistic at 30,500)")
        for seed in args.shift_seeds:
            kept = Path(f"docs/results/pretrained/fig5_sac_cpu-s{seed}.pt")
            own = args.runs / "fig5_sac_cpu" / f"s{seed}" / "checkpoints" / "ckpt-000030000.pt"
            c30 = CheckpointStore.load(own if own.is_file() else kept)
            cells = []
            for kind in ("mass", "friction"):
                run = args.runs / f"fig7_sac_{kind}" / f"s{seed}"
                buf = CheckpointStore.load(run / "checkpoints" / "ckpt-000035000.pt")
                buf = buf["parts"]["learner"]["d_real"]["rows"]
                v = feed(detector(model_at(c30)), buf[CHANGE - n * EPISODE : CHANGE + 2 * EPISODE])
                cells.append(f"{v[-1]:6.2f}")
            print(f"{seed:4d} | " + " | ".join(cells))
    if args.live_seeds:
        print("\n# live check: seed g | logged statistic at 30,500 | replayed")
        for seed in args.live_seeds:
            pre = args.runs / "fig5_sac_cpu" / f"s{seed}"
            cfg = load_config(pre / "config.yaml")
            ref = cfg.switching.rescored.calibration_episodes
            m30 = model_at(CheckpointStore.load(pre / "checkpoints" / "ckpt-000030000.pt"))
            for g in GRAVITIES:
                run = (args.live_runs or args.runs / "fig7_sac_cpu") / f"gravity={g}-s{seed}"
                buf = CheckpointStore.load(run / "checkpoints" / "ckpt-000035000.pt")
                buf = buf["parts"]["learner"]["d_real"]["rows"]
                least = cfg.switching.rescored.min_reference
                det = RescoredDetector(
                    m30, calibration_episodes=ref, min_reference=least, calibration_decisions=0
                )
                feed(det, buf[CHANGE - ref * EPISODE : CHANGE + 2 * EPISODE])
                live = logged(run, "watch/rescored/score")[CHANGE + 2 * EPISODE]
                print(f"{seed:4d} {g:>5s} | {live:.6f} | {det.envs[0].last_decision:.6f}")
    print(
        "\n# why: seed | the dimension g=6.81's first episode moves most | the spread of the "
        "10 episodes before the change: logged / scored by the model of 27,500 / by the "
        "model of 30,000 | g=6.81's 2nd episode's gated mean logged (scored after a refit on "
        "the 1st) vs scored by the model of 30,000"
    )
    for seed in args.seeds:
        pre = args.runs / "fig5_sac_cpu" / f"s{seed}"
        c30 = CheckpointStore.load(pre / "checkpoints" / "ckpt-000030000.pt")
        m30, rows = model_at(c30), c30["parts"]["learner"]["d_real"]["rows"]
        m27 = model_at(CheckpointStore.load(pre / "checkpoints" / "ckpt-000027500.pt"))
        run = args.runs / "fig7_sac_cpu" / f"gravity=6.81-s{seed}"
        buf = CheckpointStore.load(run / "checkpoints" / "ckpt-000035000.pt")
        buf = buf["parts"]["learner"]["d_real"]["rows"]
        one = torch.stack(
            [gated_means(m30, rows[a : a + EPISODE]) for a in range(27500, CHANGE, EPISODE)]
        )
        first = gated_means(m30, buf[CHANGE : CHANGE + EPISODE])
        dim = int(((first - one.mean(0)) / one.std(0)).abs().argmax())  # the change's
        key = f"watch/evidence/rg{dim}"
        live = logged(pre, key)
        spread_logged = statistics.stdev(
            [live[s] for s in sorted(live) if CHANGE - 10 * EPISODE < s <= CHANGE]
        )
        by27 = torch.stack(
            [gated_means(m27, rows[a : a + EPISODE]) for a in range(27500, CHANGE, EPISODE)]
        )
        second_live = logged(run, key)[CHANGE + 2 * EPISODE]
        second_frozen = float(gated_means(m30, buf[CHANGE + EPISODE : CHANGE + 2 * EPISODE])[dim])
        print(
            f"{seed:4d} | {dim:2d} | {spread_logged:.3f} / {float(by27[:, dim].std()):.3f} / "
            f"{float(one[:, dim].std()):.3f} | "
            f"{second_live:+.3f} vs {second_frozen:+.3f}"
        )


if __name__ == "__main__":
    main()
