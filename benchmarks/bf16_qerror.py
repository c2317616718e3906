"""How far a trained critic's Q values move when parts of it run in bfloat16.

    python benchmarks/bf16_qerror.py [docs/results/pretrained/fig5_sac_cpu-s0.pt ...]

Loads the critics of a kept pretraining (30,000 real steps of MBPO SAC on
HalfCheetah-v5) and its newest 4,096 ``D_real`` transitions, and compares the twin Q
values of float32 with: every layer's GEMM under a bfloat16 autocast; only the
observation inputs rounded to bfloat16 (everything else float32); the last layer in
float32 (what the first three-seed runs of 2026-12-24 ran); the first and last
layers in float32 and the hidden-to-hidden one in bfloat16 — what ``sac.precision:
bfloat16`` runs (:func:`fastslow.sac.plain.float32_linear`). For scale it prints the
Q range, how much Q moves when the batch's actions are shuffled, and the largest
observation magnitudes. The numbers behind "bfloat16" in docs/sac.md
(``benchmarks/results/bf16-qerror.txt``).
"""

from __future__ import annotations

import sys

import torch
from torch import nn

from fastslow.experiments.package import load_packaged
from fastslow.sac import make_sac


def _q_mixed(params, obs: torch.Tensor, act: torch.Tensor, bf16: set[int]) -> torch.Tensor:
    """Twin Q with the layers in ``bf16`` (0 first, 1 hidden, 2 last) in bfloat16."""

    def cast(t: torch.Tensor, layer: int) -> torch.Tensor:
        return t.bfloat16() if layer in bf16 else t.float()

    (w0, b0), (w1, b1), (w2, b2) = params
    k, out = w0.shape[0], w0.shape[1]
    x = torch.cat([obs, act], -1)
    h = nn.functional.linear(
        cast(x, 0), cast(w0.reshape(k * out, -1), 0), cast(b0.reshape(k * out), 0)
    )
    h = h.view(-1, k, out).transpose(0, 1)
    h = torch.baddbmm(cast(b1.unsqueeze(1), 1), cast(torch.relu(h), 1), cast(w1.transpose(1, 2), 1))
    h = torch.baddbmm(cast(b2.unsqueeze(1), 2), cast(torch.relu(h), 2), cast(w2.transpose(1, 2), 2))
    return h.squeeze(-1).float()


def main(paths: list[str]) -> None:
    torch.set_num_threads(1)
    for path in paths:
        _, meta, state = load_packaged(path)
        learner = state["parts"]["learner"]
        rows = learner["d_real"]["rows"]
        obs, act = rows["observation"][-4096:], rows["action"][-4096:]
        sac = make_sac(obs.shape[-1], -torch.ones(act.shape[-1]), torch.ones(act.shape[-1]))
        sac.loss.load_state_dict(learner["sac_loss"])
        loss = sac.loss
        params = loss._critics(loss.qvalue_network_params)
        with torch.no_grad():
            q32 = loss._q(params, obs, act)
            variants = {
                "every layer in bfloat16 (a plain autocast)": _q_mixed(params, obs, act, {0, 1, 2}),
                "first and hidden layers in bfloat16, last float32": _q_mixed(
                    params, obs, act, {0, 1}
                ),
                "observation inputs rounded to bfloat16 only": loss._q(
                    params, obs.bfloat16().float(), act.bfloat16().float()
                ),
                "hidden layer in bfloat16, first and last float32 (sac.precision)": _q_mixed(
                    params, obs, act, {1}
                ),
            }
            with torch.autocast("cpu", dtype=torch.bfloat16):
                ours = loss._q(params, obs, act)
            mixed = variants[list(variants)[-1]]
            gap = float((ours - mixed).abs().max())  # the library's path vs this one
            shuffled = loss._q(params, obs, act.roll(1, 0))
        print(f"## {path} (seed {meta.get('seed')}, {learner['sac_updates']} SAC updates)\n")
        print(
            f"Q range {float(q32.min()):.1f} to {float(q32.max()):.1f}, mean "
            f"{float(q32.mean()):.1f}; |Q(s, a') - Q(s, a)| for shuffled actions: mean "
            f"{float((shuffled - q32).abs().mean()):.3f}; largest |observation| "
            f"{float(obs.abs().max()):.1f}\n"
        )
        print(
            f"(sac.precision's own path, FastSACLoss._q under autocast, differs from the "
            f"last row's by at most {gap:.2e})\n"
        )
        print("| variant | mean abs Q error | max abs Q error |\n| --- | --- | --- |")
        for name, q in variants.items():
            err = (q - q32).abs()
            print(f"| {name} | {float(err.mean()):.4f} | {float(err.max()):.4f} |")
        print()


if __name__ == "__main__":
    main(sys.argv[1:] or [f"docs/results/pretrained/fig5_sac_cpu-s{s}.pt" for s in (0, 1, 2)])
