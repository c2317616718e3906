"""Would scoring a change's episodes with the model of before it flag it sooner?

    python benchmarks/bias_frozen_model.py [--runs DIR] [--seeds 6 7 8 9 10 11] [--episodes 6]

After a change the agent refits its model after every episode, and the bias detector
(:class:`~fastslow.switching.BiasDetector`) scores each episode with the model as it is
then, so part of a change's bias is absorbed before the detector has seen two episodes
of it. A detector that scored against a *lagged snapshot* of the model (fitted before
the change for the first episodes after it) would see the whole bias for longer. This
script measures what that lever could give, without new runs, on the Fig. 7 SAC runs
continued from the from-scratch pretrainings (``recipes/paper/fig7_sac_cpu.yaml`` with
``switching.watch=[mbcd,learned,bias,evidence]``, change at 30,000, detectors continued):

- the pre-change model is the one in the seed's kept pretraining
  (``docs/results/pretrained/fig5_sac_cpu-s<seed>.pt``), which scored the first episode
  after the change live;
- the post-change transitions are the real replay buffer in the run's last checkpoint
  (``<runs>/fig7_sac_cpu/gravity=<g>-s<seed>/checkpoints/ckpt-000035000.pt``; the run
  directories are not in the repository: this report needs them);
- the bias detector restored from the pretraining (as ``switching.continue_detectors``
  restores it) is fed, per episode, either the gated mean the run logged (``live``: it
  must reproduce the committed delay) or the gated mean under the frozen pre-change model
  (``frozen``: every one of the first ``--episodes`` episodes scored as a detector
  lagged by at least that many refits would score it).

For each run it prints the first episode's largest difference between the logged and
the recomputed gated mean (the check that the replay is the run's), the alarm delay of
both, and each episode's largest ``|u|`` under both. The frozen detector's reference is
the live one's (the pretraining's episodes, scored unlagged): a lagged detector's
reference would be scored by lagged models too, and stale models spread a learning
agent's stationary evidence further, so the frozen delays are an optimistic bound on
what the lever gives.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch
from tensordict import TensorDictBase

from fastslow.experiments.checkpoint import CheckpointStore
from fastslow.models import GaussianEnsemble
from fastslow.switching import BiasDetector
from fastslow.switching.evidence import GATE, residual_evidence

CHANGE, EPISODE, DIMS = 30000, 250, 18
GRAVITIES = ("4.81", "6.81", "12.81", "14.81")


def frozen_model(pretrained: dict) -> GaussianEnsemble:
    """The kept pretraining's dynamics model (HalfCheetah: 17 + 6 inputs)."""
    model = GaussianEnsemble(17, 6)
    model.load_state_dict(pretrained["parts"]["learner"]["model"])
    return model.eval()


def restored_bias(pretrained: dict) -> BiasDetector:
    """The bias detector as the pretraining left it (what ``continue_detectors`` restores)."""
    det = BiasDetector()
    det.load_state_dict(pretrained["parts"]["envs"]["watch"]["bias"]["state"])
    return det


def gated_mean(model: GaussianEnsemble, rows: TensorDictBase) -> tuple[list[float], float]:
    """The episode's gated mean residual and gated share, as the evidence watcher logs them."""
    res, nov = residual_evidence(
        model,
        rows["observation"],
        rows["action"],
        rows["next", "observation"],
        rows["next", "reward"],
    )
    gated = nov < GATE
    return res[gated].double().mean(0).tolist(), float(gated.double().mean())


def logged(run: Path) -> dict[int, tuple[list[float], float]]:
    """``end step -> (gated mean, share)`` of every episode the run's evidence watcher logged."""
    out = {}
    for line in (run / "metrics.jsonl").read_text().splitlines():
        r = json.loads(line)
        if "watch/evidence/rg0" in r:
            out[r["step"]] = (
                [r[f"watch/evidence/rg{d}"] for d in range(DIMS)],
                r["watch/evidence/gated"],
            )
    return out


def largest_u(det: BiasDetector, m: list[float]) -> str:
    """The largest ``|u_d|`` of ``m`` against the detector's reference ("-": recalibrating)."""
    if not det.calibrated:
        return "-"
    reference = det.envs[0].history[: det.calibration_episodes]
    return f"{max(abs(v) for v in det._standardised(reference, m)):.1f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=Path, default=Path("runs"))
    ap.add_argument("--seeds", type=int, nargs="+", default=[6, 7, 8, 9, 10, 11])
    ap.add_argument("--episodes", type=int, default=6)
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(
        "# run: first-episode check | delay live, frozen | largest |u| per episode, live / frozen"
    )
    better = same = 0
    for seed in args.seeds:
        pre = CheckpointStore.load(f"docs/results/pretrained/fig5_sac_cpu-s{seed}.pt")
        model = frozen_model(pre)
        for g in GRAVITIES:
            run = args.runs / "fig7_sac_cpu" / f"gravity={g}-s{seed}"
            ckpt = CheckpointStore.load(run / "checkpoints" / "ckpt-000035000.pt")
            buffer = ckpt["parts"]["learner"]["d_real"]["rows"]
            live_log = logged(run)
            live, frozen = restored_bias(pre), restored_bias(pre)
            delay: dict[str, int | None] = {"live": None, "frozen": None}
            us, check = [], 0.0
            for k in range(args.episodes):
                start = CHANGE + k * EPISODE
                mf, share_f = gated_mean(model, buffer[start : start + EPISODE])
                ml, share_l = live_log[start + EPISODE]
                if k == 0:  # the first episode was scored live by this very model
                    check = max(abs(a - b) for a, b in zip(mf, ml, strict=True))
                us.append(f"{largest_u(live, ml)}/{largest_u(frozen, mf)}")
                for name, det, m, share in (
                    ("live", live, ml, share_l),
                    ("frozen", frozen, mf, share_f),
                ):
                    if det.update(m, share) and delay[name] is None:
                        delay[name] = (k + 1) * EPISODE
            shown = {k: "miss" if v is None else str(v) for k, v in delay.items()}
            print(
                f"gravity={g}-s{seed}: {check:.1e} | {shown['live']}, {shown['frozen']} | "
                + " ".join(us)
            )
            if delay["frozen"] is not None and (
                delay["live"] is None or delay["frozen"] < delay["live"]
            ):
                better += 1
            elif delay["frozen"] == delay["live"]:
                same += 1
    print(f"# frozen earlier in {better} runs, the same in {same}")


if __name__ == "__main__":
    main()
