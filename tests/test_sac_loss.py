"""FastSACLoss equals TorchRL's SACLoss: every loss term and every gradient."""

import pytest
import torch
from tensordict import TensorDict
from torchrl.objectives import SoftUpdate, ValueEstimators

from fastslow import keys
from fastslow.sac import FastSACLoss, SACUpdate, make_sac

OBS, ACT, B = 7, 3, 64
TERMS = ("loss_actor", "loss_qvalue", "loss_alpha")


def _batch(low: torch.Tensor, high: torch.Tensor, terminal: bool) -> TensorDict:
    term = torch.zeros(B, 1, dtype=torch.bool)
    if terminal:
        term[::4] = True
    return TensorDict(
        {
            keys.OBSERVATION: torch.randn(B, OBS),
            keys.ACTION: low + (high - low) * torch.rand(B, ACT),
            keys.NEXT: {
                keys.OBSERVATION: torch.randn(B, OBS),
                keys.REWARD: torch.randn(B, 1),
                keys.DONE: term.clone(),
                keys.TERMINATED: term,
            },
        },
        [B],
    )


def _losses_and_grads(sac, batch: TensorDict, seed: int) -> tuple[dict, dict]:
    torch.manual_seed(seed)  # the same action draws for both losses
    out = sac.loss(batch.clone())
    grads = {}
    for term in TERMS:
        sac.loss.zero_grad(set_to_none=True)
        out[term].backward(retain_graph=True)
        grads[term] = {
            name: p.grad.clone() for name, p in sac.loss.named_parameters() if p.grad is not None
        }
    return {k: out[k].detach() for k in (*TERMS, "alpha", "entropy")}, grads


@pytest.mark.parametrize("terminal", [False, True])
@pytest.mark.parametrize("bounds", ["unit", "affine"])
def test_fast_loss_equals_torchrl_sac_loss(terminal: bool, bounds: str) -> None:
    torch.manual_seed(0)
    if bounds == "unit":
        low, high = -torch.ones(ACT), torch.ones(ACT)
    else:
        low, high = torch.tensor([-2.0, 0.0, -1.0]), torch.tensor([1.0, 3.0, 1.0])
    ref = make_sac(OBS, low, high, hidden_size=32, alpha_init=0.3, loss="torchrl")
    fast = make_sac(OBS, low, high, hidden_size=32, alpha_init=0.3, loss="fast")
    assert isinstance(fast.loss, FastSACLoss) and not isinstance(ref.loss, FastSACLoss)
    fast.loss.load_state_dict(ref.loss.state_dict())  # the same parameters
    batch = _batch(low, high, terminal)
    out_ref, g_ref = _losses_and_grads(ref, batch, seed=1)
    out_fast, g_fast = _losses_and_grads(fast, batch, seed=1)
    for k, v in out_ref.items():
        assert torch.allclose(out_fast[k], v, rtol=1e-5, atol=1e-6), (k, out_fast[k], v)
    for term in TERMS:
        assert g_fast[term].keys() == g_ref[term].keys(), term
        assert g_ref[term], term  # every term trains something
        for name, g in g_ref[term].items():
            rel = (g_fast[term][name] - g).norm() / g.norm().clamp_min(1e-12)
            assert rel < 1e-5, (term, name, float(rel))
    # the actor loss must not reach the critics, the critic loss not the actor
    assert not any("qvalue" in n for n in g_fast["loss_actor"])
    assert not any("actor" in n for n in g_fast["loss_qvalue"])


def test_terminal_transitions_do_not_bootstrap() -> None:
    """With gamma's term removed (terminated), the critic target is the reward alone."""
    torch.manual_seed(0)
    sac = make_sac(OBS, -torch.ones(ACT), torch.ones(ACT), hidden_size=16)
    batch = _batch(-torch.ones(ACT), torch.ones(ACT), terminal=True)
    batch[keys.NEXT, keys.TERMINATED][:] = True
    out = sac.loss.losses(
        batch[keys.OBSERVATION],
        batch[keys.ACTION],
        batch[keys.NEXT, keys.REWARD],
        batch[keys.NEXT, keys.OBSERVATION] * 1e3,  # next states cannot matter
        batch[keys.NEXT, keys.TERMINATED],
    )
    with torch.no_grad():
        q = sac.loss._q(
            sac.loss._critics(sac.loss.qvalue_network_params),
            batch[keys.OBSERVATION],
            batch[keys.ACTION],
        )
    expected = (q - batch[keys.NEXT, keys.REWARD].reshape(-1)).pow(2).sum(0).mean()
    assert torch.allclose(out[1], expected)


def test_fast_loss_trains_like_the_reference_and_shares_checkpoints() -> None:
    """Ten updates from the same start and draws end at the same parameters."""
    torch.manual_seed(0)
    low, high = -torch.ones(ACT), torch.ones(ACT)
    ref, fast = (make_sac(OBS, low, high, hidden_size=32, loss=k) for k in ("torchrl", "fast"))
    fast.loss.load_state_dict(ref.loss.state_dict())
    batches = [_batch(low, high, terminal=i % 2 == 1) for i in range(10)]
    ends = []
    for sac in (ref, fast):
        update = SACUpdate(sac)
        torch.manual_seed(3)
        for b in batches:
            update(b.clone(), metrics=False)
        ends.append(sac.loss.state_dict())
    for k, v in ends[0].items():
        assert torch.allclose(ends[1][k], v, rtol=1e-4, atol=1e-6), k


def test_soft_update_moves_the_fast_loss_targets() -> None:
    sac = make_sac(OBS, -torch.ones(ACT), torch.ones(ACT), hidden_size=16)
    updater = SoftUpdate(sac.loss, tau=0.5)
    with torch.no_grad():
        for p in sac.loss.qvalue_network_params.values(True, True):
            p.add_(1.0)
    before = sac.loss.target_qvalue_network_params.clone()
    updater.step()
    after = sac.loss.target_qvalue_network_params
    for k, v in before.items(True, True):
        assert not torch.equal(v, after[k]), k


def test_fast_loss_rejects_what_it_cannot_compute() -> None:
    sac = make_sac(OBS, -torch.ones(ACT), torch.ones(ACT), hidden_size=16)
    with pytest.raises(ValueError, match="TD\\(0\\) target only"):
        sac.loss.make_value_estimator(ValueEstimators.TDLambda, gamma=0.9, lmbda=0.9)
    batch = _batch(-torch.ones(ACT), torch.ones(ACT), terminal=False)
    batch.set("priority_weight", torch.ones(B))
    with pytest.raises(NotImplementedError, match=r"sac\.loss=torchrl"):
        sac.loss(batch)
    with pytest.raises(ValueError, match="loss must be 'fast' or 'torchrl'"):
        make_sac(OBS, -torch.ones(ACT), torch.ones(ACT), loss="jax")  # type: ignore[arg-type]


def test_deferred_nan_guard_names_the_window() -> None:
    sac = make_sac(OBS, -torch.ones(ACT), torch.ones(ACT), hidden_size=16)
    update = SACUpdate(sac, nan_check_every=4)
    good = _batch(-torch.ones(ACT), torch.ones(ACT), terminal=False)
    bad = good.clone()
    bad[keys.NEXT, keys.REWARD][0] = float("nan")
    update(good, metrics=False)
    update(bad, metrics=False)  # no host read yet
    update(good, metrics=False)
    with pytest.raises(FloatingPointError, match="between update 0 and 3"):
        update(good, metrics=False)


def test_fast_loss_refuses_a_critic_loss_it_does_not_compute() -> None:
    from tensordict.nn import NormalParamExtractor, TensorDictModule
    from torch import nn
    from torchrl.modules import MLP, ProbabilisticActor, TanhNormal, ValueOperator

    actor = ProbabilisticActor(
        TensorDictModule(
            nn.Sequential(
                MLP(
                    in_features=OBS, out_features=2 * ACT, num_cells=[16], activation_class=nn.ReLU
                ),
                NormalParamExtractor(),
            ),
            in_keys=["observation"],
            out_keys=["loc", "scale"],
        ),
        in_keys=["loc", "scale"],
        distribution_class=TanhNormal,
    )
    critic = ValueOperator(
        MLP(in_features=OBS + ACT, out_features=1, num_cells=[16], activation_class=nn.ReLU),
        ["observation", "action"],
    )
    with pytest.raises(ValueError, match="loss_function='l2'"):
        FastSACLoss(actor, critic, target_entropy=-float(ACT))  # SACLoss's smooth_l1
    loss = FastSACLoss(actor, critic, loss_function="l2", target_entropy=-float(ACT))
    assert loss._log_radius.shape == ()  # scalar bounds: the log-det counts per dimension
    a, logp = loss._sample(torch.randn(4, OBS))
    assert a.shape == (4, ACT) and logp.shape == (4,)
