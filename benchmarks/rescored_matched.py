"""The re-scored detector's statistic on state-matched residuals, on the runs' checkpoints.

    python benchmarks/rescored_matched.py --runs DIR --seeds 25 26 27 28 \
        [--pretrain ... --gravity ... --mass ... --friction ...] [--k 10] [--stride 5] \
        [--extra SEED:STEP ...] [--out FILE]

:class:`~fastslow.switching.RescoredDetector` compares a pair's gated mean residual with
its reference's mean and spread over episodes. The model's bias depends on the state and
action, so where the policy starts to visit other parts of the reference's states (seed
2 at 29,750, as its SAC began to run: a false alarm on a pair wholly inside the
reference's support, ``rescored-support-2-4.txt``), the pair's mean moves with no change
of dynamics. Matched, each of the pair's gated transitions is compared with the ``k``
gated reference transitions nearest to it in standardised (observation, action): the
episode's statistic is the mean of the residual differences ``r_t - mean(r_nn(t))``, and
the reference's mean and spread are those of each reference episode matched the same way
against the *other* reference episodes (leave one episode out). Under a change of the
visited states alone the differences stay near zero; under a change of dynamics they
carry its bias. The reference is strided by ``--stride``.

Decided by :class:`~fastslow.switching.RescoredDetector` itself (``match_neighbours``,
``match_stride``; ``--gate``: with the support gate at 0.99 as well), fed the real
transitions like ``benchmarks/rescored_support.py``: stationary pairs decided at
28,000-30,000 with the model of 27,500 (staler than live after the first), the changes at
30,500 with the model of 30,000 (as live), and pairs named by ``--extra``; ``--set
KEY=VALUE`` passes further detector arguments to both (e.g. ``support_episodes=5``,
with ``--gate``). Chosen-on seeds
all: a measurement to decide whether a held-out run is worth it, not a test.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import torch
from tensordict import TensorDictBase

from fastslow.experiments.checkpoint import CheckpointStore
from fastslow.models import GaussianEnsemble

sys.path.insert(0, str(Path(__file__).resolve().parent))
from rescored_checkpoints import EPISODE, add_run_arguments, change_runs, feed, model_at
from rescored_oos import nanmax

from fastslow.switching import RescoredDetector

CHANGE = 30000


def matched(
    model: GaussianEnsemble,
    rows: TensorDictBase,
    k: int,
    stride: int,
    gate: bool = False,
    extra: dict[str, object] | None = None,
) -> dict[str, float]:
    """The pair (the last two episodes of ``rows``) against the 30 before it, decided by
    :class:`~fastslow.switching.RescoredDetector` itself, plain and matched (never
    alarming: the threshold is infinite). ``gate``: with the support gate (0.99);
    ``extra``: further detector arguments (``--set``)."""
    out = {}
    for name, neighbours in (("plain", None), ("matched", k)):
        det = RescoredDetector(
            model,
            calibration_decisions=0,
            margin=0.0,
            threshold=math.inf,
            support_quantile=0.99 if gate else None,
            match_neighbours=neighbours,
            match_stride=stride,
            **(extra or {}),
        )
        v = feed(det, rows)[-1]
        if not math.isnan(v):
            out[name] = v
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_run_arguments(ap)
    ap.add_argument("--k", type=int, default=10)
    ap.add_argument("--stride", type=int, default=5)
    ap.add_argument("--gate", action="store_true", help="with the support gate on the pair")
    ap.add_argument("--extra", nargs="*", default=[], help="SEED:STEP pairs (model of 27,500)")
    ap.add_argument(
        "--set", nargs="*", default=[], help="KEY=VALUE detector arguments (JSON values)"
    )
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    torch.set_num_threads(1)
    extra = {k: json.loads(v) for k, _, v in (item.partition("=") for item in args.set)}
    n = RescoredDetector().calibration_episodes
    lines = [
        f"# python benchmarks/rescored_matched.py --seeds {' '.join(map(str, args.seeds))} "
        f"--pretrain {args.pretrain} --gravity {args.gravity} --mass {args.mass} "
        f"--friction {args.friction} --k {args.k} --stride {args.stride}"
        + (" --gate" if args.gate else "")
        + (f" --extra {' '.join(args.extra)}" if args.extra else "")
        + (f" --set {' '.join(args.set)}" if args.set else ""),
        "# statistic plain / matched, "
        + ("both with the support gate (0.99)" if args.gate else "no support gate")
        + "; the floor is 4",
    ]

    def out(line: str) -> None:
        print(line, flush=True)
        lines.append(line)

    def fmt(d: dict[str, float]) -> str:
        return " / ".join(f"{d.get(k, math.nan):.2f}" for k in ("plain", "matched"))

    for seed in args.seeds:
        pre = args.runs / args.pretrain / f"s{seed}"
        m27 = model_at(CheckpointStore.load(pre / "checkpoints" / "ckpt-000027500.pt"))
        c30 = CheckpointStore.load(pre / "checkpoints" / "ckpt-000030000.pt")
        m30, rows = model_at(c30), c30["parts"]["learner"]["d_real"]["rows"]
        stat = [
            matched(
                m27, rows[stop - (n + 2) * EPISODE : stop], args.k, args.stride, args.gate, extra
            )
            for stop in range(28000, CHANGE + 1, EPISODE)
        ]
        top = {k: nanmax([d.get(k, math.nan) for d in stat]) for k in ("plain", "matched")}
        out(
            f"seed {seed}: stationary 28,000-30,000 (model of 27,500), plain "
            + " ".join(f"{d.get('plain', math.nan):.2f}" for d in stat)
            + f" (max {top['plain']:.2f}); matched "
            + " ".join(f"{d.get('matched', math.nan):.2f}" for d in stat)
            + f" (max {top['matched']:.2f})"
        )
        weakest = {k: math.inf for k in top}
        for name, run in change_runs(args, seed):
            ck = run / "checkpoints" / "ckpt-000035000.pt"
            if not ck.exists():
                continue
            buf = CheckpointStore.load(ck)["parts"]["learner"]["d_real"]["rows"]
            d = matched(
                m30,
                buf[CHANGE - n * EPISODE : CHANGE + 2 * EPISODE],
                args.k,
                args.stride,
                args.gate,
                extra,
            )
            out(f"  {name:14s} at 30,500 (model of 30,000): plain / matched {fmt(d)}")
            if name.startswith("gravity"):
                weakest = {k: min(weakest[k], d.get(k, math.nan)) for k in top}
        out(
            "  weakest gravity change / largest stationary: plain / matched "
            + " / ".join(f"{weakest[k] / top[k]:.2f}" for k in top)
        )
    for item in args.extra:
        seed, step = (int(x) for x in item.split(":"))
        pre = args.runs / args.pretrain / f"s{seed}"
        m27 = model_at(CheckpointStore.load(pre / "checkpoints" / "ckpt-000027500.pt"))
        rows = CheckpointStore.load(pre / "checkpoints" / "ckpt-000030000.pt")
        rows = rows["parts"]["learner"]["d_real"]["rows"]
        d = matched(
            m27, rows[step - (n + 2) * EPISODE : step], args.k, args.stride, args.gate, extra
        )
        out(f"seed {seed} pair decided at {step:,} (model of 27,500): plain / matched {fmt(d)}")
    if args.out:
        args.out.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
