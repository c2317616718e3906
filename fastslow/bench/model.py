"""Model benchmarks: batched ensemble vs a per-member loop; FLOP rate vs matmul."""

from __future__ import annotations

import copy

import torch
from torch import nn

from fastslow.bench.common import Result, matmul_gflops, per_second
from fastslow.models import EnsembleTrainer, GaussianEnsemble

__all__ = ["run"]

OBS, ACT = 17, 6  # HalfCheetah-v5


def _loop_members(model: GaussianEnsemble) -> list[nn.Sequential]:
    """The same networks as separate nn.Sequential modules: the per-member baseline."""
    nets = []
    for m in range(model.members):
        mods: list[nn.Module] = []
        for layer in [*model.layers, model.head]:
            lin = nn.Linear(layer.in_features, layer.out_features)
            with torch.no_grad():
                lin.weight.copy_(layer.weight[m].T)
                lin.bias.copy_(layer.bias[m, 0])
            mods += [lin, nn.SiLU()]
        nets.append(nn.Sequential(*mods[:-1]))
    return nets


def _flops_per_row(model: GaussianEnsemble) -> int:
    return sum(2 * layer.in_features * layer.out_features for layer in [*model.layers, model.head])


def run(quick: bool = False) -> list[Result]:
    """Forward and training throughput of the batched ensemble, and its FLOP rate."""
    torch.manual_seed(0)
    configs = [("paper 2x200", 2)] if quick else [("paper 2x200", 2), ("mbrl-lib 4x200", 4)]
    return [r for label, layers in configs for r in _bench(label, layers, quick)]


def _bench_forward(
    model: GaussianEnsemble, nets: list[nn.Sequential], rows: int, label: str, repeat: int
) -> Result:
    x = torch.randn(model.members, rows, OBS + ACT)
    with torch.no_grad():
        torch.testing.assert_close(
            model(x)[0][0], nets[0](x[0])[:, : model.out_dim], rtol=1e-4, atol=1e-4
        )
        ours = per_second(model.members * rows, lambda: model(x), repeat=repeat)
        base = per_second(
            model.members * rows, lambda: [n(x[m]) for m, n in enumerate(nets)], repeat=repeat
        )
    return Result(
        f"model/forward[{label}, {rows} rows]",
        "samples/s",
        ours,
        base,
        "per-member loop of nn.Sequential (same nets)",
        ours / base,
        f"7 members x {rows} rows, no grad",
    )


def _bench(label: str, layers: int, quick: bool) -> list[Result]:
    repeat = 3 if quick else 7
    model = GaussianEnsemble(OBS, ACT, members=7, elites=5, hidden_layers=layers, hidden_size=200)
    nets = _loop_members(model)
    # 400 rows per member: a population-400 plan with every candidate on every member;
    # 8192: an MBPO rollout batch.
    results = [
        _bench_forward(model, nets, rows, label, repeat)
        for rows in ((400,) if quick else (400, 8192))
    ]

    rows = 2048 if quick else 8192
    x = torch.randn(model.members, rows, OBS + ACT)
    flops = _flops_per_row(model) * model.members * rows
    with torch.no_grad():
        rate = per_second(flops / 1e9, lambda: model(x), repeat=repeat)
    peak = matmul_gflops(2048 if quick else 4096)
    results.append(
        Result(
            f"model/forward_flops[{label}]",
            "GFLOP/s",
            rate,
            peak,
            "float32 matmul on this machine",
            rate / peak,
            "share of the matmul ceiling (goal >= 0.8)",
        )
    )

    trainer = EnsembleTrainer(model)
    bs = 256
    xb = torch.randn(model.members, bs, OBS + ACT)
    yb = torch.randn(model.members, bs, model.out_dim)
    wb = torch.ones(model.members, bs)
    opts = [torch.optim.Adam(n.parameters(), lr=1e-3) for n in nets]

    def ours_step() -> None:
        loss, _, _ = trainer.loss(xb, yb, wb)
        trainer.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        trainer.optimizer.step()

    trainer16 = EnsembleTrainer(copy.deepcopy(model), autocast=torch.bfloat16)

    def bf16_step() -> None:  # what EnsembleTrainer.fit runs per minibatch
        loss, _, _ = trainer16.minibatch_loss(xb, yb, wb)
        trainer16.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        trainer16.optimizer.step()

    def loop_step() -> None:
        for m, (net, opt) in enumerate(zip(nets, opts, strict=True)):
            out = net(xb[m])
            mean, logvar = out[:, : model.out_dim], out[:, model.out_dim :]
            loss = 0.5 * (((mean - yb[m]) ** 2) * torch.exp(-logvar) + logvar).mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()

    def ours_steps() -> None:
        for _ in range(20):
            ours_step()

    def loop_steps() -> None:
        for _ in range(20):
            loop_step()

    def bf16_steps() -> None:
        for _ in range(20):
            bf16_step()

    work = model.members * bs * 20
    ours = per_second(work, ours_steps, repeat=repeat)
    base = per_second(work, loop_steps, repeat=repeat)
    results.append(
        Result(
            f"model/train[{label}]",
            "samples/s",
            ours,
            base,
            "per-member loop of nn.Sequential + Adam each",
            ours / base,
            "7 members x 256 per minibatch, forward+backward+Adam",
        )
    )
    bf16 = per_second(work, bf16_steps, repeat=repeat)
    ours = per_second(work, ours_steps, repeat=repeat)  # again, around the bf16 timing
    results.append(
        Result(
            f"model/train_bf16[{label}]",
            "samples/s",
            bf16,
            ours,
            "ours in float32",
            bf16 / ours,
            "model.precision=bfloat16 (hidden layers under autocast; head, NLL and Adam "
            "float32); pays only on a CPU with bf16 units (the report's cpu)",
        )
    )
    return results
