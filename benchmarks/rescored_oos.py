"""The re-scored detector with an out-of-sample reference, on the runs' checkpoints.

    python benchmarks/rescored_oos.py --runs DIR --seeds 25 26 27 28 29 30 2 4 \
        [--pretrain fig5_sac_cpu --gravity ... --mass ... --friction ...] [--out FILE]

:class:`~fastslow.switching.RescoredDetector` scores a pair of episodes and its
30-episode reference with the model of the pair's start. That model was fitted on the
reference's trained rows but on none of the pair's, so the reference is scored in
sample and the pair out of sample. The trainer's fixed holdout
(:meth:`~fastslow.models.EnsembleTrainer.holdout_mask`, 20 % of ``D_real``'s rows at the
recipes' ``holdout_ratio``; its seed and offset read from each checkpoint) was
never trained on: scored on its rows only, the reference is out of sample too. This
replays, on what the checkpoints hold (the layout of ``benchmarks/rescored_support.py``):

- **in-sample gap**: over the 30 episodes before 30,000 and the model of 30,000 (fitted
  on their trained rows), per dimension the mean over episodes of (held-out rows' gated
  mean minus trained rows'), in units of the trained rows' spread over episodes, and the
  ratio of the held-out rows' spread to the trained rows' (the held-out rows are a fifth
  as many, so their spread has five times the sampling variance);
- **decisions** under three references: ``all`` (today's: every row), ``held-out`` (the
  reference's held-out rows only; the pair's every row), ``held-out, corrected`` (the
  same mean, its spread corrected for the held-out means' extra sampling variance: the
  between-episode variance of the held-out means less the mean within-episode variance
  of a held-out mean, plus that of a full-episode mean, each estimated from the episodes'
  rows split in halves, which keeps the residuals' autocorrelation);
  stationary pairs decided at 28,000-30,000 with the model of 27,500 (staler than live
  after the first), and the changes at 30,000 decided at 30,500 with the model of 30,000
  (as live).

Chosen-on seeds, all of them: this is the measurement that decides whether the option
is worth a held-out run, not a test of it.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import torch
from tensordict import TensorDictBase

from fastslow.experiments.checkpoint import CheckpointStore
from fastslow.models import EnsembleTrainer, GaussianEnsemble
from fastslow.switching import RescoredDetector
from fastslow.switching.evidence import residual_evidence

sys.path.insert(0, str(Path(__file__).resolve().parent))
from rescored_checkpoints import EPISODE, add_run_arguments, change_runs, model_at

CHANGE = 30000
DET = RescoredDetector()
KINDS = ("all", "held-out", "corrected")


def nanmax(values: list[float]) -> float:
    """The largest of ``values`` that is not NaN (NaN if none)."""
    return max((v for v in values if not math.isnan(v)), default=math.nan)


def holdout(ckpt: dict, n: int) -> torch.Tensor:
    """The first ``n`` rows' fixed-holdout mask, from the checkpoint's trainer state
    (its ``split_seed`` and ``row_offset``; the recipes' default ratio of 0.2)."""
    state = ckpt["parts"]["learner"]["trainer"]
    trainer = EnsembleTrainer(GaussianEnsemble(2, 1, members=2, elites=1))
    trainer.split_seed, trainer.row_offset = int(state["split_seed"]), int(state["row_offset"])
    return trainer.holdout_mask(n)


def evidence(model: GaussianEnsemble, rows: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
    """Residuals ``[N, D]`` (float64) and the novelty gate ``[N]`` of ``rows``."""
    r, nov = residual_evidence(
        model, rows["observation"], rows["action"], rows["next", "observation"],
        rows["next", "reward"],
    )  # fmt: skip
    return r.double(), nov < DET.gate


def episode_means(
    r: torch.Tensor, gated: torch.Tensor, keep: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor] | None:
    """An episode's gated mean over the ``keep`` rows and the variance of that mean
    (from its two halves' means, which keeps the rows' autocorrelation); None: too few."""
    if float(gated.double().mean()) < DET.min_share:
        return None
    g = gated & keep
    if int(g.sum()) < 4:
        return None
    idx = g.nonzero().squeeze(-1)
    half = len(idx) // 2
    m1, m2 = r[idx[:half]].mean(0), r[idx[half:]].mean(0)
    return r[idx].mean(0), (m1 - m2) ** 2 / 4  # var of the mean of two halves


def statistic(ua: torch.Tensor, ub: torch.Tensor) -> float:
    """The persistence rule's statistic on two episodes' standardised means."""
    both = torch.where(ua * ub > 0, torch.minimum(ua.abs(), ub.abs()), torch.zeros_like(ua))
    return float(both.max())


def decide(model: GaussianEnsemble, rows: TensorDictBase, held: torch.Tensor) -> dict[str, float]:
    """The pair (the last two episodes of ``rows``) against the 30 before it, three ways."""
    n = DET.calibration_episodes
    r, gated = evidence(model, rows)
    eps = [slice(k * EPISODE, (k + 1) * EPISODE) for k in range(n + 2)]
    every = torch.ones(len(rows), dtype=torch.bool)
    pair = [episode_means(r[s], gated[s], every[s]) for s in eps[n:]]
    if any(p is None for p in pair):
        return {}
    (a, _), (b, _) = pair  # type: ignore[misc]
    out = {}
    full = [episode_means(r[s], gated[s], every[s]) for s in eps[:n]]
    ho = [episode_means(r[s], gated[s], held[s]) for s in eps[:n]]
    full = [m for m in full if m is not None]
    ho = [m for m in ho if m is not None]
    if len(full) >= DET.min_reference:
        mean = torch.stack([m for m, _ in full]).mean(0)
        std = torch.stack([m for m, _ in full]).std(0).clamp_min(1e-3)
        out["all"] = statistic((a - mean) / std, (b - mean) / std)
    if len(ho) >= DET.min_reference:
        means = torch.stack([m for m, _ in ho])
        mean, std = means.mean(0), means.std(0).clamp_min(1e-3)
        out["held-out"] = statistic((a - mean) / std, (b - mean) / std)
        within_ho = torch.stack([v for _, v in ho]).mean(0)
        within_full = torch.stack([v for _, v in full]).mean(0) if full else within_ho
        corrected = (means.var(0) - within_ho).clamp_min(0) + within_full
        std_c = corrected.sqrt().clamp_min(1e-3)
        out["corrected"] = statistic((a - mean) / std_c, (b - mean) / std_c)
    return out


def gap(model: GaussianEnsemble, rows: TensorDictBase, held: torch.Tensor) -> str:
    """The in-sample gap over the 30 episodes of ``rows`` (module docstring)."""
    r, gated = evidence(model, rows)
    tr, ho = [], []
    for k in range(len(rows) // EPISODE):
        s = slice(k * EPISODE, (k + 1) * EPISODE)
        t, h = episode_means(r[s], gated[s], ~held[s]), episode_means(r[s], gated[s], held[s])
        if t is not None and h is not None:
            tr.append(t[0])
            ho.append(h[0])
    tr_, ho_ = torch.stack(tr), torch.stack(ho)
    spread = tr_.std(0).clamp_min(1e-3)
    shift = (ho_ - tr_).mean(0) / spread
    ratio = ho_.std(0) / spread
    d = int(shift.abs().argmax())
    return (
        f"{len(tr)} episodes; (held-out - trained) / trained spread: largest |.| "
        f"{float(shift[d]):+.2f} (dim {d}), median |.| {float(shift.abs().median()):.2f}; "
        f"spread ratio held-out/trained median {float(ratio.median()):.2f}, range "
        f"{float(ratio.min()):.2f}-{float(ratio.max()):.2f}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_run_arguments(ap)
    ap.add_argument("--extra", nargs="*", default=[], help="SEED:STEP stationary decisions")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    torch.set_num_threads(1)
    n = DET.calibration_episodes
    lines = [
        f"# python benchmarks/rescored_oos.py --seeds {' '.join(map(str, args.seeds))} "
        f"--pretrain {args.pretrain} --gravity {args.gravity} --mass {args.mass} "
        f"--friction {args.friction}" + (f" --extra {' '.join(args.extra)}" if args.extra else ""),
        "# statistic with the reference of every row (all) / held-out rows (ho) / held-out "
        "rows, spread corrected (hoc); the floor is 4",
    ]

    def out(line: str) -> None:
        print(line, flush=True)
        lines.append(line)

    def fmt(d: dict[str, float]) -> str:
        return " ".join(f"{d.get(k, math.nan):.2f}" for k in KINDS)

    for seed in args.seeds:
        pre = args.runs / args.pretrain / f"s{seed}"
        c27 = CheckpointStore.load(pre / "checkpoints" / "ckpt-000027500.pt")
        c30 = CheckpointStore.load(pre / "checkpoints" / "ckpt-000030000.pt")
        m27, m30 = model_at(c27), model_at(c30)
        rows = c30["parts"]["learner"]["d_real"]["rows"]
        held = holdout(c30, len(rows))
        out(
            f"seed {seed}: in-sample gap, model of 30,000: "
            + gap(m30, rows[CHANGE - n * EPISODE : CHANGE], held[CHANGE - n * EPISODE : CHANGE])
        )
        stat: list[dict[str, float]] = []
        for stop in range(28000, CHANGE + 1, EPISODE):
            s = slice(stop - (n + 2) * EPISODE, stop)
            stat.append(decide(m27, rows[s], held[s]))
        for k in KINDS:
            vals = [d.get(k, math.nan) for d in stat]
            out(
                f"  stationary 28,000-30,000 (model of 27,500), {k:9s}: "
                + " ".join(f"{v:.2f}" for v in vals)
                + f"  max {nanmax(vals):.2f}"
            )
        weakest = {k: math.inf for k in KINDS}
        for name, run in change_runs(args, seed):
            ck = run / "checkpoints" / "ckpt-000035000.pt"
            if not ck.exists():
                continue
            ck_ = CheckpointStore.load(ck)
            buf = ck_["parts"]["learner"]["d_real"]["rows"]
            s = slice(CHANGE - n * EPISODE, CHANGE + 2 * EPISODE)
            h = holdout(ck_, len(buf))
            d = decide(m30, buf[s], h[s])
            out(f"  {name:14s} at 30,500 (model of 30,000): all/ho/hoc {fmt(d)}")
            if name.startswith("gravity"):
                weakest = {k: min(weakest[k], d.get(k, math.nan)) for k in KINDS}
        ratio = {k: weakest[k] / nanmax([x.get(k, math.nan) for x in stat]) for k in KINDS}
        out(
            "  weakest gravity change / largest stationary: all/ho/hoc "
            + " ".join(f"{ratio[k]:.2f}" for k in KINDS)
        )
    for item in args.extra:
        seed, step = (int(x) for x in item.split(":"))
        pre = args.runs / args.pretrain / f"s{seed}"
        m27 = model_at(CheckpointStore.load(pre / "checkpoints" / "ckpt-000027500.pt"))
        ck_ = CheckpointStore.load(pre / "checkpoints" / "ckpt-000030000.pt")
        rows = ck_["parts"]["learner"]["d_real"]["rows"]
        held = holdout(ck_, len(rows))
        s = slice(step - (n + 2) * EPISODE, step)
        out(
            f"seed {seed} pair decided at {step:,} (model of 27,500): all/ho/hoc "
            f"{fmt(decide(m27, rows[s], held[s]))}"
        )
    if args.out:
        args.out.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
