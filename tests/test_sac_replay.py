"""The fast path's sampling and target update equal TorchRL's, bit for bit."""

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import (
    LazyTensorStorage,
    ListStorage,
    SamplerWithoutReplacement,
    TensorDictReplayBuffer,
)
from torchrl.objectives import SoftUpdate

from fastslow import keys
from fastslow.agents.mbpo_learner import MBPOLearner, MBPOModel, MBPOSchedule
from fastslow.agents.real_data import make_real_buffer
from fastslow.models import EnsembleTrainer, GaussianEnsemble
from fastslow.sac import (
    FastSoftUpdate,
    SACUpdate,
    Transitions,
    make_sac,
    sample_transitions,
    samples_directly,
)

OBS, ACT = 5, 2


def _rows(n: int, start: float = 0.0) -> TensorDict:
    term = torch.rand(n, 1) < 0.1
    return TensorDict(
        {
            keys.OBSERVATION: start + torch.randn(n, OBS),
            keys.ACTION: torch.rand(n, ACT) * 2 - 1,
            keys.NEXT: {
                keys.OBSERVATION: torch.randn(n, OBS),
                keys.REWARD: torch.randn(n, 1),
                keys.DONE: term.clone(),
                keys.TERMINATED: term,
            },
            keys.COLLECTED_AT: torch.arange(n),
        },
        [n],
    )


def _assert_same(fast: Transitions, ref: TensorDict) -> None:
    for key, value in zip(keys.TRANSITION, fast, strict=True):
        assert torch.equal(value, ref.get(key)), key


def test_sample_transitions_draws_the_rows_torchrl_draws() -> None:
    buffer = make_real_buffer(1000)
    buffer.extend(_rows(300))
    assert samples_directly(buffer)  # the direct path is the one compared
    for seed in range(3):
        torch.manual_seed(seed)
        ref = buffer.sample(64)
        torch.manual_seed(seed)
        fast = sample_transitions(buffer, 64)
        _assert_same(fast, ref)
    # and the global RNG is left where TorchRL leaves it
    torch.manual_seed(7)
    buffer.sample(32)
    after_ref = torch.rand(3)
    torch.manual_seed(7)
    sample_transitions(buffer, 32)
    assert torch.equal(torch.rand(3), after_ref)


def _halve(batch: TensorDict) -> TensorDict:
    return batch.apply(lambda x: x / 2 if x.is_floating_point() else x)


@pytest.mark.parametrize(
    "make",
    [
        lambda: TensorDictReplayBuffer(
            storage=LazyTensorStorage(500), sampler=SamplerWithoutReplacement()
        ),
        lambda: TensorDictReplayBuffer(storage=ListStorage(500)),
        lambda: TensorDictReplayBuffer(storage=LazyTensorStorage(500), collate_fn=_halve),
        lambda: TensorDictReplayBuffer(storage=LazyTensorStorage(500), batch_size=16, prefetch=2),
    ],
    ids=["without-replacement", "list-storage", "collate-fn", "prefetch"],
)
def test_other_buffers_go_through_torchrl_sample(make) -> None:
    buffer = make()
    buffer.extend(_rows(100))
    assert not samples_directly(buffer)
    calls = []
    sample = buffer.sample

    def spy(*args, **kwargs):
        calls.append(args)
        return sample(*args, **kwargs)

    buffer.sample = spy
    torch.manual_seed(0)
    got = sample_transitions(buffer, 16)
    assert calls == [(16,)] and got.batch_size == 16
    if buffer._collate_fn is _halve:  # what buffer.sample returns: collated
        torch.manual_seed(0)
        _assert_same(got, sample(16))
        torch.manual_seed(0)
        raw = buffer.storage._storage[buffer.storage._rand_given_ndim(16)]
        assert torch.equal(got.observation, raw[keys.OBSERVATION] / 2)


def test_learner_keeps_torchrl_sampling_for_other_buffers() -> None:
    learner = _learner("fast")
    assert learner._direct()
    learner.d_real = TensorDictReplayBuffer(storage=ListStorage(1000))
    learner.d_real.extend(_rows(50))
    assert not learner._direct() and isinstance(learner._batch(), TensorDict)


def test_sample_transitions_refuses_an_empty_buffer() -> None:
    with pytest.raises(RuntimeError, match="empty"):
        sample_transitions(make_real_buffer(10), 4)


def test_transitions_round_trip_and_cat() -> None:
    rows = _rows(8)
    t = Transitions.from_tensordict(rows)
    _assert_same(t, rows)
    assert t.reward is rows.get((keys.NEXT, keys.REWARD))  # the fields' names hold
    assert t.next_observation is rows.get((keys.NEXT, keys.OBSERVATION))
    assert t.terminated is rows.get((keys.NEXT, keys.TERMINATED))
    _assert_same(Transitions.from_tensordict(t.to_tensordict()), rows)
    both = Transitions.cat([t, Transitions.from_tensordict(_rows(4, start=10.0))])
    assert both.batch_size == 12 and torch.equal(both.observation[:8], t.observation)


def _leaves(a, b, name: str):
    """The leaves of loss parameter group ``name`` of two SAC modules, paired."""
    pa, pb = getattr(a.loss, name), getattr(b.loss, name)
    return zip(pa.values(True, True), pb.values(True, True), strict=True)


def test_fast_soft_update_equals_torchrl_soft_update() -> None:
    torch.manual_seed(0)
    fast = make_sac(OBS, -torch.ones(ACT), torch.ones(ACT), hidden_size=16, tau=0.05)
    ref = make_sac(OBS, -torch.ones(ACT), torch.ones(ACT), hidden_size=16, tau=0.05)
    ref.loss.load_state_dict(fast.loss.state_dict())
    assert type(fast.target_update) is FastSoftUpdate
    reference = SoftUpdate(ref.loss, tau=0.05)
    for step in range(5):
        with torch.no_grad():  # move the critics so that the targets have work to do
            for a, b in _leaves(fast, ref, "qvalue_network_params"):
                noise = torch.randn_like(a)
                a.add_(noise)
                b.add_(noise)
        fast.target_update.step()
        reference.step()
        for a, b in _leaves(fast, ref, "target_qvalue_network_params"):
            assert torch.equal(a, b), step
    # a checkpoint loaded into the loss (other values) is what the next step moves
    torch.manual_seed(1)
    other = make_sac(OBS, -torch.ones(ACT), torch.ones(ACT), hidden_size=16, tau=0.05)
    fast.loss.load_state_dict(other.loss.state_dict())
    ref.loss.load_state_dict(other.loss.state_dict())
    fast.target_update.step()
    reference.step()
    for a, b in _leaves(fast, ref, "target_qvalue_network_params"):
        assert torch.equal(a, b)


def test_fast_soft_update_needs_init_as_torchrl() -> None:
    sac = make_sac(OBS, -torch.ones(ACT), torch.ones(ACT), hidden_size=8)
    sac.target_update.initialized = False
    with pytest.raises(Exception, match="initialized"):
        sac.target_update.step()


@pytest.mark.parametrize("loss", ["fast", "torchrl"])
def test_an_update_on_transitions_equals_one_on_a_tensordict(loss: str) -> None:
    torch.manual_seed(0)
    a = make_sac(OBS, -torch.ones(ACT), torch.ones(ACT), hidden_size=16, loss=loss)
    b = make_sac(OBS, -torch.ones(ACT), torch.ones(ACT), hidden_size=16, loss=loss)
    b.loss.load_state_dict(a.loss.state_dict())
    up_a, up_b = SACUpdate(a), SACUpdate(b)
    batches = [_rows(32).select(*keys.TRANSITION) for _ in range(4)]
    for batch in batches:
        torch.manual_seed(1)
        m_a = up_a(batch)
        torch.manual_seed(1)
        m_b = up_b(Transitions.from_tensordict(batch))
        assert m_a == m_b
    for (name, p), q in zip(a.loss.named_parameters(), b.loss.parameters(), strict=True):
        assert torch.equal(p, q), name


def _learner(loss: str) -> MBPOLearner:
    torch.manual_seed(0)
    sac = make_sac(OBS, -torch.ones(ACT), torch.ones(ACT), hidden_size=16, loss=loss)
    model = GaussianEnsemble(OBS, ACT, hidden_size=8, members=2, elites=1)
    mbpo = MBPOModel(
        model=model,
        trainer=EnsembleTrainer(model),
        d_art=TensorDictReplayBuffer(storage=LazyTensorStorage(1000)),
    )
    learner = MBPOLearner(
        sac,
        SACUpdate(sac),
        make_real_buffer(1000),
        mbpo,
        schedule=MBPOSchedule(batch_size=40, real_ratio=0.25),
    )
    learner.d_real.extend(_rows(200))
    mbpo.d_art.extend(_rows(300, start=5.0).select(*keys.TRANSITION))
    return learner


def test_the_learners_batches_are_the_rows_of_the_torchrl_path() -> None:
    fast, ref = _learner("fast"), _learner("torchrl")
    for seed in range(3):
        torch.manual_seed(seed)
        got = fast._batch()
        torch.manual_seed(seed)
        want = ref._batch()
        assert isinstance(got, Transitions) and got.batch_size == 40
        assert fast._direct() and not isinstance(want, Transitions)
        _assert_same(got, want)
