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


def test_the_sac_modules_take_the_plain_path() -> None:
    sac = make_sac(5, -torch.ones(2), torch.ones(2), hidden_size=16)
    assert sac.loss._actor_fn.plain and sac.fast_actor._net_fn.plain


def _head(mlp: nn.Module) -> nn.Sequential:
    return nn.Sequential(mlp, NormalParamExtractor())


def test_plain_actor_is_the_modules_or_falls_back_for_any_mlp() -> None:
    class MyLinear(nn.Linear):
        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return super().forward(x) * 2

    class MySequential(nn.Sequential):
        def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
            return super().forward(x * 0)

    slopes = nn.Sequential(
        nn.Linear(3, 8), nn.LeakyReLU(0.01), nn.Linear(8, 8), nn.LeakyReLU(0.5), nn.Linear(8, 4)
    )
    cases = {
        "leaky slopes per layer": (_head(slopes), True),
        "wrong order": (_head(nn.Sequential(nn.Linear(3, 8), nn.Linear(8, 8), nn.ReLU(),
                                            nn.Linear(8, 4))), False),
        "two activations in a row": (_head(nn.Sequential(nn.Linear(3, 8), nn.Tanh(), nn.Tanh(),
                                                         nn.Linear(8, 4))), False),
        "Linear subclass": (_head(nn.Sequential(MyLinear(3, 8), nn.ReLU(), nn.Linear(8, 4))),
                            False),
        "Sequential subclass": (MySequential(nn.Sequential(nn.Linear(3, 4)),
                                             NormalParamExtractor()), False),
    }  # fmt: skip
    x = torch.randn(6, 3)
    for what, (net, plain) in cases.items():
        actor = PlainActor(net)
        assert actor.plain == plain, what
        for ours, theirs in zip(actor(x), net(x), strict=True):
            assert torch.equal(ours, theirs), what


def test_plain_actor_runs_hooks_and_reads_its_head_live() -> None:
    net = _head(nn.Sequential(nn.Linear(3, 8), nn.ReLU(), nn.Linear(8, 4)))
    actor = PlainActor(net)
    x = torch.randn(5, 3)
    handle = net[0][2].register_forward_hook(lambda mod, inp, out: out + 1.0)
    assert torch.equal(actor(x)[0], net(x)[0])  # a hook registered later: the module's call
    handle.remove()
    net[1].scale_lb = 0.9  # the head changed after construction
    assert torch.equal(actor(x)[1], net(x)[1]) and bool((actor(x)[1] >= 0.9).all())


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


def test_linear_layers_pairs_each_linear_with_its_activation() -> None:
    mlp = nn.Sequential(nn.Linear(2, 4), nn.LeakyReLU(0.3), nn.Linear(4, 4), nn.LeakyReLU(0.1),
                        nn.Linear(4, 1))  # fmt: skip
    assert linear_layers(mlp, "critic") == [("0", mlp[1]), ("2", mlp[3]), ("4", None)]
    with pytest.raises(TypeError, match="Dropout"):
        linear_layers(nn.Sequential(nn.Linear(2, 2), nn.Dropout(), nn.Linear(2, 1)), "critic")
    with pytest.raises(TypeError, match=r"Linear layer \(1\) where an activation"):
        linear_layers(nn.Sequential(nn.Linear(2, 2), nn.Linear(2, 2)), "critic")
    mlp[0].register_forward_pre_hook(lambda mod, inp: None)
    with pytest.raises(TypeError, match="hooks"):
        linear_layers(mlp, "critic")


def test_fast_loss_keeps_each_critic_layers_activation() -> None:
    from tensordict import TensorDict
    from torchrl.modules import MLP, ValueOperator
    from torchrl.objectives import SACLoss

    from fastslow.sac import FastSACLoss

    sac = make_sac(5, -torch.ones(2), torch.ones(2), hidden_size=16)
    torch.manual_seed(0)
    critic = ValueOperator(
        MLP(in_features=7, out_features=1, num_cells=[16, 16], activation_class=nn.LeakyReLU,
            activation_kwargs=[{"negative_slope": 0.01}, {"negative_slope": 0.7}]),
        in_keys=["observation", "action"],
    )  # fmt: skip
    kw = {"num_qvalue_nets": 2, "loss_function": "l2", "delay_qvalue": True}
    torch.manual_seed(1)
    ours = FastSACLoss(sac.actor, critic, **kw)
    torch.manual_seed(1)
    ref = SACLoss(sac.actor, critic, **kw)
    ref.load_state_dict(ours.state_dict())
    batch = TensorDict({"observation": torch.randn(32, 5), "action": torch.rand(32, 2),
        "next": {"observation": torch.randn(32, 5), "reward": torch.randn(32, 1),
                 "done": torch.zeros(32, 1, dtype=torch.bool),
                 "terminated": torch.zeros(32, 1, dtype=torch.bool)}}, [32])  # fmt: skip
    torch.manual_seed(2)
    a = ours(batch.clone())["loss_qvalue"]
    torch.manual_seed(2)
    b = ref(batch.clone())["loss_qvalue"]
    torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)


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


def test_merged_step_falls_back_for_schedulers_unfused_betas_and_new_groups(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    calls = _fused_calls(monkeypatch)
    scheduled = _sac()
    torch.optim.lr_scheduler.StepLR(scheduled.actor_opt, step_size=1000)
    _train(scheduled, 3)
    assert calls == [6, 6, 1] * 3
    calls.clear()
    betas = _sac()
    betas.alpha_opt.param_groups[0]["betas"] = (0.5, 0.999)
    _train(betas, 3)
    assert calls == [6, 6, 1] * 3
    calls.clear()
    torch.manual_seed(0)
    unfused = SACUpdate(make_sac(5, -torch.ones(2), torch.ones(2), hidden_size=8), fused=False)
    _train(unfused, 2)
    assert calls == []
    # a group added later: the three steps, and its gradients cleared every update
    grown = _sac()
    _train(grown, 2)
    extra = torch.nn.Parameter(torch.ones(3))
    grown.critic_opt.add_param_group({"params": [extra]})
    calls.clear()
    batch = _transitions()
    for _ in range(3):
        extra.grad = torch.ones(3)  # a stale gradient, as a user's own backward leaves it
        grown(batch, metrics=False)
        assert extra.grad is None  # cleared before the backward, never written
    assert len(calls) == 9
