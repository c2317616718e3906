"""The SAC hot path without module calls: bitwise the modules' and optimizers' results."""

import copy

import pytest
import torch
from tensordict.nn import NormalParamExtractor
from torch import nn

import fastslow.sac.update as update_mod
from fastslow.sac import SACUpdate, make_sac
from fastslow.sac.plain import PlainActor, linear_layers
from fastslow.sac.replay import Transitions


def _transitions(n: int = 64, seed: int = 1) -> Transitions:
    g = torch.Generator().manual_seed(seed)
    return Transitions(
        torch.randn(n, 5, generator=g),
        torch.rand(n, 2, generator=g) * 2 - 1,
        torch.randn(n, 5, generator=g),
        torch.randn(n, 1, generator=g),
        torch.zeros(n, 1, dtype=torch.bool),
        torch.rand(n, 1, generator=g) < 0.2,
    )


def _sac(seed: int = 0) -> SACUpdate:
    torch.manual_seed(seed)
    return SACUpdate(make_sac(5, -2 * torch.ones(2), torch.ones(2), hidden_size=32))


@pytest.mark.parametrize("shape", [(7, 5), (5,), (3, 4, 5)])
def test_plain_actor_is_bitwise_the_modules(shape: tuple[int, ...]) -> None:
    sac = make_sac(5, -torch.ones(2), torch.ones(2), hidden_size=32)
    net = sac.actor.module[0].module
    actor = PlainActor(net)
    assert actor.plain
    obs = torch.randn(*shape) * 3
    for ours, theirs in zip(actor(obs), net(obs), strict=True):
        assert torch.equal(ours, theirs)
    # gradients too: the same ops, so the same backward
    (actor(obs)[1].sum() + actor(obs)[0].sum()).backward()
    ours = [p.grad.clone() for p in net.parameters()]
    net.zero_grad()
    (net(obs)[1].sum() + net(obs)[0].sum()).backward()
    assert all(torch.equal(a, p.grad) for a, p in zip(ours, net.parameters(), strict=True))


def test_plain_actor_reads_the_live_weights() -> None:
    sac = make_sac(5, -torch.ones(2), torch.ones(2), hidden_size=16)
    net = sac.actor.module[0].module
    actor = PlainActor(net)
    with torch.no_grad():
        for p in net.parameters():
            p.add_(0.5)
    obs = torch.randn(4, 5)
    assert torch.equal(actor(obs)[0], net(obs)[0])


def test_plain_actor_falls_back_to_the_module_for_other_networks() -> None:
    class Odd(nn.Module):
        def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            return x, x.exp()

    exp_head = nn.Sequential(nn.Linear(3, 4), NormalParamExtractor(scale_mapping="exp"))
    for net in (Odd(), nn.Sequential(nn.Linear(3, 4), nn.Dropout(), nn.Linear(4, 4)), exp_head):
        actor = PlainActor(net)
        assert not actor.plain
    x = torch.randn(2, 3)
    assert torch.equal(PlainActor(exp_head)(x)[1], exp_head(x)[1])


def test_linear_layers_keeps_the_activation_instance() -> None:
    mlp = nn.Sequential(nn.Linear(2, 4), nn.LeakyReLU(0.3), nn.Linear(4, 1))
    names, act = linear_layers(mlp, "critic")
    assert names == ["0", "2"] and act is mlp[1]
    with pytest.raises(TypeError, match="Dropout"):
        linear_layers(nn.Sequential(nn.Linear(2, 2), nn.Dropout(), nn.Linear(2, 1)), "critic")


def _fused_calls(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    calls: list[int] = []
    real = torch._fused_adam_

    def counting(params, *args, **kwargs):  # type: ignore[no-untyped-def]
        calls.append(len(params))
        return real(params, *args, **kwargs)

    monkeypatch.setattr(torch, "_fused_adam_", counting)
    return calls


def _train(update: SACUpdate, n: int, seed: int = 5) -> None:
    batch = _transitions()
    torch.manual_seed(seed)
    for _ in range(n):
        update(batch, metrics=False)


def _same(a: SACUpdate, b: SACUpdate) -> bool:
    sa, sb = a.sac.loss.state_dict(), b.sac.loss.state_dict()
    if not all(torch.equal(sa[k], sb[k]) for k in sa):
        return False
    for oa, ob in zip(a._opts, b._opts, strict=True):
        for pa, pb in zip(oa.param_groups[0]["params"], ob.param_groups[0]["params"], strict=True):
            for k in ("exp_avg", "exp_avg_sq", "step"):
                if not torch.equal(oa.state[pa][k], ob.state[pb][k]):
                    return False
    return True


def test_one_fused_adam_call_is_bitwise_the_three_steps(monkeypatch: pytest.MonkeyPatch) -> None:
    ours, ref = _sac(), _sac()
    calls = _fused_calls(monkeypatch)
    _train(ours, 12)
    # the first update initialises the three optimizers' state (three steps), then one call
    assert calls[:3] == [6, 6, 1] and calls[3:] == [13] * 11
    monkeypatch.setattr(update_mod, "_merged_adam", lambda opts: None)
    calls.clear()
    _train(ref, 12)
    assert len(calls) == 36
    assert _same(ours, ref)


def test_merged_step_survives_a_checkpoint_and_falls_back_when_not_the_same(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    first = _sac()
    _train(first, 4)
    ours, ref = _sac(seed=3), _sac(seed=3)
    for u in (ours, ref):
        u.sac.loss.load_state_dict(first.sac.loss.state_dict())
        for name, opt in u.optimizers().items():  # a copy, as from a checkpoint file
            opt.load_state_dict(copy.deepcopy(first.optimizers()[name].state_dict()))
    calls = _fused_calls(monkeypatch)
    _train(ours, 5, seed=9)
    assert calls == [13] * 5  # loaded state: merged from the first update
    real_merge = update_mod._merged_adam
    monkeypatch.setattr(update_mod, "_merged_adam", lambda opts: None)
    _train(ref, 5, seed=9)
    assert _same(ours, ref)
    # a different learning rate for the critics: three steps again, each with its own
    monkeypatch.setattr(update_mod, "_merged_adam", real_merge)
    ours.critic_opt.param_groups[0]["lr"] = 1e-3
    calls.clear()
    _train(ours, 2)
    assert calls == [6, 6, 1] * 2
    # an optimizer hook also takes the three steps (the hook must run)
    ours.critic_opt.param_groups[0]["lr"] = ours.actor_opt.param_groups[0]["lr"]
    seen: list[int] = []
    handle = ours.actor_opt.register_step_post_hook(lambda *a: seen.append(1))
    calls.clear()
    _train(ours, 2)
    handle.remove()
    assert seen == [1, 1] and calls == [6, 6, 1] * 2
