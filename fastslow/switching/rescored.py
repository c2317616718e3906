"""A persistence detector whose reference is re-scored by the model that scores the pair.

Beyond the paper (experimental). :class:`~fastslow.switching.PersistenceDetector` compares
each episode's novelty-gated mean signed residual with a reference of earlier episodes
*as they were scored then*, each by the model of its own time. On HalfCheetah two things
weaken it (``benchmarks/rescored_checkpoints.py``, which re-scores the real transitions
of the committed runs' checkpoints):

* the reference's spread is partly the spread *between models* — the model is refitted
  after every episode, and each refit moves its bias a little — not only between
  episodes: in the dimension a gravity change moves most, the 10 episodes before the
  change spread less scored by one model than as logged on 10 of 13 seeds where that
  model was fitted on none of them, on all 13 where it was fitted on them, as this
  detector's reference is (seed 18: 0.057 logged, 0.040 and 0.040);
* the model refitted after the first episode of a change can absorb part of it before
  the second is scored (seed 18, g = 6.81: that episode's gated mean +0.199 as logged,
  +0.352 scored by the model of before the change; higher so on 9 of 13 seeds).

This detector scores everything one decision reads with **one model**: at the end of
episode ``k`` the model as it was when episode ``k - 1`` began (a copy the detector keeps:
it has seen neither ``k - 1`` nor ``k``) re-scores the raw transitions of the
``calibration_episodes`` episodes before ``k - 1`` (the reference: data that model was
fitted on) and of the pair ``k - 1``, ``k``. Per dimension it standardises the pair's
gated means by the reference's mean and spread, ``u_d = (m_d - a_d) / b_d``, and raises a
change where both ``|u_d|`` exceed ``threshold`` with the same sign (the persistence rule;
the statistic is the larger over dimensions of the smaller ``|u_d|`` where the signs agree,
else 0). A change that starts at an episode's start is first decided on two episodes
after it (500 real steps at HalfCheetah's 250-step episodes).

The threshold adapts to how far a learning agent's stationary pairs reach: the first
``calibration_decisions`` decisions after arming and after each alarm raise no alarm, and
later ones alarm above ``max(threshold, margin x`` the largest statistic of the last
``calibration_decisions`` decisions``)``. Early in learning, when the policy and the model
change fastest, stationary pairs read high (up to 10.5 on the held-out seeds 21-22, where a
fixed threshold of 4 raised three false alarms: ``benchmarks/results/rescored-prediction.txt``).

The support gate (``support_quantile``, off by default; experimental). The model's bias
depends on the state, so a pair's residual bias is comparable with its reference's only
where the pair visits states the reference visited. The novelty gate (ensemble
disagreement) is meant to drop the rest, but on seed 27 the ensemble agreed on two
training episodes of a cheetah on its back and kept 96-98 % of their transitions, and the
rule read them as a change (a false alarm at 22,000:
``benchmarks/results/rescored-prediction.txt``). With the gate, a pair's transition counts
only where its observation, standardised per dimension by the reference's, is no farther
from the nearest (strided) reference observation than the ``support_quantile`` quantile
of the reference observations' distances to the nearest observation of another
reference episode; a pair episode with fewer than ``support_min_share`` of its
transitions left carries no evidence. It drops states, not episodes: after a gravity
change to 4.81 the cheetah flies higher, and on seed 25 only 17 % of one of the change's
first two episodes lies inside (at a quantile of 0.99), yet the change still reads far
above the threshold on them
(``benchmarks/rescored_support.py``, report ``benchmarks/results/rescored-support.txt``).
Live on the held-out seeds 29-30 with it on (``support_quantile=0.99``): no false alarm,
8 of 8 gravity changes at 500 steps; neither seed's pretraining had a flipped cheetah, so
whether it removes that kind of false alarm is not measured. What it cannot do: a change
that takes the agent wholly outside the states the reference visited is not decided
until the reference holds such states; and a false alarm on states the reference did
visit (seed 2's at 29,750, as SAC began to run) it does not touch.

The steady support (``support_episodes``, with the support gate; 1 by default, which is
the gate alone; experimental). The gate keeps a pair's state if *one* reference episode
came near it. On seed 31 four of the 30 reference episodes had spent 41-60 % of their
steps with the cheetah on its back (a fifth 10 %), so a pair of two flipped episodes lay
inside the support and alarmed (23,750, with matched residuals: 16.55 against 8.17).
Where few episodes went, the model was fitted on few transitions: its error on the
reference's own visits there (in sample) says little of its error on the pair's (out of
sample). With ``support_episodes = m`` a pair state counts only where observations of at
least ``m`` distinct reference episodes lie within the gate's radius. The radius itself
is unchanged: a quantile of the reference's own distances between episodes, so a mode
that only one reference episode visited widens it. ``m = 5`` with ``support_min_share =
0.05`` was chosen on the states alone (``benchmarks/rescored_shares.py``, report
``benchmarks/results/rescored-shares.txt``: seed 31's flipped pair keeps 9.6 % and 12.8 %
of its states at ``m = 5``, seed 25's change to g = 4.81 8 % of its second episode), then
checked on the checkpoints of seeds 2, 4 and 25-36 (``rescored-steady.txt``: the gravity
changes' statistics move by -12 % to +20 %, body mass on seed 28 falls from 17.25 to
9.84, and seed 28's friction, the only one above 4 before, from 6.94 to 2.63) and
exactly on seeds 27 and 31's pretrainings re-run with a checkpoint after every refit
(``benchmarks/rescored_dense.py``, ``rescored-dense.txt``): seed 31's flipped pair reads
5.22, below the adaptive threshold of 8.11 there but above the floor of 4; no alarm on
either seed (``m = 3``: 17.18, the alarm stays). All chosen on. Held out, live on seeds
37-38 with gate, matching and ``m = 5`` (``benchmarks/results/rescored-prediction.txt``):
no false alarm, 8 of 8 gravity changes at 500 steps. Off by default.

Matched residuals (``match_neighbours``, off by default; experimental). The model's bias
depends on the state and action, so where the policy starts to visit another part of the
reference's states, the pair's gated mean moves with no change of dynamics: seed 2's false
alarm at 29,750, as its SAC began to run, was on a pair wholly inside the reference's
support. Matched, each gated transition's residual is compared with the mean residual of
its ``match_neighbours`` nearest gated reference transitions of *other* episodes, in
(observation, action) standardised by the reference's: an episode's evidence is the mean
of those differences, and the reference's mean and spread are its own episodes' matched
the same way (each against the others). Where only the visited states change, the
differences stay near zero; a change of dynamics moves them by its bias. Replayed on the
checkpoints of seeds 25-30, 2 and 4 (``benchmarks/rescored_matched.py``, chosen on: report
``benchmarks/results/rescored-matched.txt``, with the support gate) it reads seed 2's
false-alarm pair 3.26 instead of 6.28 and the weakest gravity change of those seeds
6.46 instead of 5.67.

The evidence per transition is :func:`~fastslow.switching.evidence.residual_evidence`
(``x = (s' - s, r)``, elites' mean, total variance) with the novelty gate; an episode
with fewer than ``min_share`` gated transitions carries no evidence (a pair with one
such episode is not decided; the reference keeps the others and needs at least
``min_reference`` of them). It records only while armed (the agent's fitted model given,
:meth:`DetectorWatch.arm <fastslow.switching.watch.DetectorWatch.arm>`), so its first
decision comes ``calibration_episodes + 2`` episodes after arming and its first possible
alarm ``calibration_decisions`` later; after an alarm it forgets every recorded episode
(the reference must be the new dynamics') and waits as long again.

Cost: it keeps the raw transitions of ``calibration_episodes + 2`` episodes and up to two
copies of the model's weights in its checkpointed state, and scores ``(calibration_episodes
+ 2) x`` an episode's transitions once per episode, at its end; the live model is not
evaluated per step.

The copy "when an episode began" is taken at the episode's first step. In this library's
loop (``frames_per_batch`` = the episode length, refits between batches) that is the model
fitted on every earlier episode; on an env whose episodes can end early (Hopper,
Walker2d) several episodes share a batch and its model, so the reference holds episodes
that model was not fitted on, and the pair may be more than one episode newer than it.
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Any

import torch
from tensordict import TensorDictBase

from fastslow import keys
from fastslow.models import GaussianEnsemble
from fastslow.switching.detectors import DetectorTransform, PerEnv, env_count, reset_mask
from fastslow.switching.evidence import residual_evidence

__all__ = ["RescoredDetector", "RescoredState"]


@dataclasses.dataclass
class RescoredState:
    """One env's state: recorded episodes, the model copies, the last statistic, alarms."""

    #: The last ``calibration_episodes + 2`` recorded episodes, oldest first, each
    #: ``[steps, obs + act + obs + 1]`` (``observation, action, next observation,
    #: reward``) on the CPU.
    episodes: list[torch.Tensor] = dataclasses.field(default_factory=list)
    #: The current episode's transitions so far.
    current: list[torch.Tensor] = dataclasses.field(default_factory=list)
    #: Whether the current episode is recorded (it began with the model armed).
    recording: bool = False
    #: Whether the current episode has had its first step.
    started: bool = False
    #: The model's weights when the last recorded episode began (the next pair's model).
    pair_weights: dict[str, torch.Tensor] | None = None
    #: The model's weights when the current episode began; they become ``pair_weights``
    #: only if the episode is recorded to its end (a resumed run restarts an episode
    #: that a checkpoint caught half-way: its first start's copy is dropped).
    pending_weights: dict[str, torch.Tensor] | None = None
    #: The observation's width (splits a recorded row).
    obs_dim: int = 0
    statistic: float = 0.0
    decisions: int = 0  # pairs decided
    #: The last decided pair's statistic (kept after an alarm, unlike ``statistic``).
    last_decision: float = 0.0
    #: The statistics of the decisions since the last alarm (the newest
    #: ``calibration_decisions`` kept: the adaptive threshold's).
    recent: list[float] = dataclasses.field(default_factory=list)
    #: The threshold of the last decision.
    threshold: float = 0.0
    #: With the support gate, the smaller share of the last scored pair's transitions
    #: inside the reference's state support (None before one, after an alarm and
    #: without the gate).
    support: float | None = None
    alarms: list[int] = dataclasses.field(default_factory=list)
    seen: int = 0  # episodes recorded

    def forget(self) -> None:
        """Forget the recorded episodes, the statistic and the recent decisions (after an alarm)."""
        self.episodes, self.statistic, self.recent = [], 0.0, []
        self.support = None


def _weights(model: GaussianEnsemble) -> dict[str, torch.Tensor]:
    return {k: v.detach().to("cpu", copy=True) for k, v in model.state_dict().items()}


class RescoredDetector(DetectorTransform):
    """The persistence rule on evidence that one lagged model scores (module docstring).

    Writes ``change`` and ``change_score`` (the last decision's statistic) like the other
    detectors; per-env state; never alarms before ``model`` is set.

    Args:
        model: The dynamics model (may be set later through :attr:`model`).
        calibration_episodes: Recorded episodes before the pair that make the reference.
        gate: A transition counts where its novelty ratio is below this.
        min_share: Episodes with a smaller share of gated transitions carry no evidence.
        min_reference: The fewest reference episodes with evidence a decision needs.
        threshold: Both episodes' ``|u_d|`` must exceed this, with the same sign.
        calibration_decisions: After arming and after each alarm, this many decisions
            raise no alarm; they, and then the newest this many, set the threshold.
        margin: The threshold is at least ``margin`` times the largest statistic of the
            last ``calibration_decisions`` decisions (0: ``threshold`` alone). While SAC
            learns fast early in a run, a stationary pair's statistic runs high; this
            follows it (``docs/fast_slow.md``).
        support_quantile: With a value, the support gate (module docstring): a pair's
            transition counts only where its observation is no farther from the
            reference's observations than this quantile of the reference's own distances
            to other reference episodes. ``None``: off (the default).
        support_stride: The support gate compares with every ``support_stride``-th
            reference observation (its cost: ``(calibration_episodes x steps /
            support_stride)²`` distances per decision).
        support_min_share: With the support gate, a pair episode with a smaller share
            of its transitions both gated and inside the support carries no evidence.
        support_episodes: With the support gate, a pair's observation is inside only
            where observations of at least this many distinct reference episodes lie
            within the gate's radius (1: the nearest one alone, the default). Above 1 it
            keeps the states the policy visits steadily (module docstring).
        match_neighbours: With a value, matched residuals (module docstring): each
            episode's evidence is the mean over its gated transitions of the residual
            less the mean residual of the ``match_neighbours`` nearest gated reference
            transitions of *other* episodes, in (observation, action) standardised by
            the reference's. ``None``: the plain gated mean (the default).
        match_stride: Matched residuals compare with every ``match_stride``-th gated
            reference transition (its cost: ``(calibration_episodes + 2) x steps x
            (calibration_episodes x steps / match_stride)`` distances per decision).

    Examples:
        >>> import torch
        >>> from torchrl.envs import GymEnv, TransformedEnv
        >>> torch.manual_seed(0)  # doctest: +ELLIPSIS
        <torch._C.Generator object at ...>
        >>> model = GaussianEnsemble(3, 1, members=3, elites=2, hidden_size=8)
        >>> det = RescoredDetector(
        ...     model, calibration_episodes=3, min_reference=2, gate=1e9, calibration_decisions=2
        ... )
        >>> env = TransformedEnv(GymEnv("Pendulum-v1", max_episode_steps=20), det)
        >>> _ = env.rollout(120, break_when_any_done=False)
        >>> det.seen, det.decisions, det.calibrated  # 6 episodes: decided on the 5th and 6th
        (6, 2, True)
    """

    def __init__(
        self,
        model: GaussianEnsemble | None = None,
        *,
        calibration_episodes: int = 30,
        gate: float = 1.0,
        min_share: float = 0.5,
        min_reference: int = 15,
        threshold: float = 4.0,
        calibration_decisions: int = 20,
        margin: float = 1.5,
        support_quantile: float | None = None,
        support_stride: int = 5,
        support_min_share: float = 0.1,
        support_episodes: int = 1,
        match_neighbours: int | None = None,
        match_stride: int = 5,
    ) -> None:
        super().__init__(
            in_keys=[keys.OBSERVATION, keys.ACTION], out_keys=[keys.CHANGE, keys.CHANGE_SCORE]
        )
        if not 2 <= min_reference <= calibration_episodes:
            raise ValueError(
                f"RescoredDetector: need 2 <= min_reference <= calibration_episodes, got "
                f"min_reference={min_reference}, calibration_episodes={calibration_episodes}"
            )
        if support_quantile is not None and not 0 < support_quantile <= 1:
            raise ValueError(
                f"RescoredDetector: support_quantile must be in (0, 1] or None, got "
                f"{support_quantile}"
            )
        if not 0 <= support_min_share <= 1:
            raise ValueError(
                f"RescoredDetector: support_min_share must be in [0, 1], got {support_min_share}"
            )
        if not 1 <= support_episodes <= calibration_episodes:
            raise ValueError(
                f"RescoredDetector: need 1 <= support_episodes <= calibration_episodes, got "
                f"support_episodes={support_episodes}, calibration_episodes="
                f"{calibration_episodes}"
            )
        if support_episodes > 1 and support_quantile is None:
            raise ValueError(
                f"RescoredDetector: support_episodes={support_episodes} needs the support "
                f"gate (a support_quantile), got support_quantile=None"
            )
        if support_stride < 1:
            raise ValueError(f"RescoredDetector: support_stride must be >= 1, got {support_stride}")
        if match_neighbours is not None and match_neighbours < 1:
            raise ValueError(
                f"RescoredDetector: match_neighbours must be >= 1 or None, got {match_neighbours}"
            )
        if match_stride < 1:
            raise ValueError(f"RescoredDetector: match_stride must be >= 1, got {match_stride}")
        self.match_neighbours, self.match_stride = match_neighbours, match_stride
        self.model = model
        self.support_quantile, self.support_stride = support_quantile, support_stride
        self.support_min_share, self.support_episodes = support_min_share, support_episodes
        self.calibration_episodes, self.min_reference = calibration_episodes, min_reference
        self.gate, self.min_share, self.threshold = gate, min_share, threshold
        self.calibration_decisions, self.margin = calibration_decisions, margin
        self.envs: PerEnv[RescoredState] = PerEnv(
            RescoredState, lambda c: c.seen == 0 and not c.current
        )
        self.__dict__["_scorer"] = None  # a copy of the model's module: not a submodule

    # env 0's state, the one env of an unbatched env
    statistic = property(lambda self: self.envs[0].statistic)
    alarms = property(lambda self: self.envs[0].alarms)
    seen = property(lambda self: self.envs[0].seen)
    decisions = property(lambda self: self.envs[0].decisions)

    @property
    def calibrated(self) -> bool:
        """Whether env 0's next decision may alarm (episodes and calibrating decisions)."""
        c = self.envs[0]
        return (
            len(c.episodes) >= self.calibration_episodes + 2
            and len(c.recent) >= self.calibration_decisions
        )

    @property
    def next_threshold(self) -> float:
        """The threshold env 0's next decision must exceed (the adaptive one)."""
        return self._bar(self.envs[0])

    def _bar(self, c: RescoredState) -> float:
        """The threshold ``c``'s next decision must exceed: the floor or margin x recent max."""
        return max(self.threshold, self.margin * max(c.recent, default=0.0))

    def summary(self, batch: TensorDictBase, prefix: str) -> dict[str, float]:
        """Env 0's decision state as ``<prefix>/<name>`` metrics, logged per episode.

        ``threshold`` is the one the next decision must exceed, ``calibrating`` 1 while
        the next decision, whenever the reference is full enough for one, raises no alarm
        (fewer than ``calibration_decisions`` since arming or the last alarm),
        ``decisions`` the pairs decided since the detector started (alarms do not reset
        it; a step of it marks a decided episode) and, with the support gate once a pair
        is scored (until an alarm), ``support``: the smaller share of the last scored
        pair's transitions inside the reference's support.
        """
        out = {
            f"{prefix}/threshold": self.next_threshold,
            f"{prefix}/calibrating": float(len(self.envs[0].recent) < self.calibration_decisions),
            f"{prefix}/decisions": float(self.decisions),
        }
        if self.envs[0].support is not None:
            out[f"{prefix}/support"] = self.envs[0].support
        return out

    def warm_episodes(self, episode_steps: int) -> int:
        """Recent episodes a warm start replays: reference, pair, calibrating decisions."""
        return self.calibration_episodes + 2 + self.calibration_decisions

    def get_extra_state(self) -> dict[str, Any]:  # noqa: D102 (nn.Module state hook)
        return {"envs": [dataclasses.asdict(c) for c in self.envs]}

    def set_extra_state(self, state: dict[str, Any]) -> None:  # noqa: D102
        envs = []
        for c in copy.deepcopy(state["envs"]):
            if "current_weights" in c:  # written before pair_weights (2026-12-25, 026f23f)
                c["pair_weights"] = c.pop("current_weights")
                c.pop("previous_weights", None)
            envs.append(RescoredState(**c))
        self.envs.replace(envs)

    def recalibrate(self) -> None:
        """Forget every env's recorded episodes."""
        for c in self.envs:
            c.forget()

    def _in_support(self, c: RescoredState) -> list[torch.Tensor]:
        """Per pair episode, whether each transition's observation is in the reference's support.

        Observations are standardised per dimension by the reference's; a pair
        observation is inside where its distance to the nearest (strided) reference
        observation is at most the ``support_quantile`` quantile of the reference
        observations' distances to the nearest one of *another* reference episode; with
        ``support_episodes`` above 1, where observations of at least that many distinct
        reference episodes lie that near.
        """
        assert self.support_quantile is not None
        o, n = c.obs_dim, self.calibration_episodes
        ref_eps = [e[:: self.support_stride, :o].double() for e in c.episodes[:n]]
        ref = torch.cat(ref_eps)
        mean, std = ref.mean(0), ref.std(0).clamp_min(1e-6)
        z = (ref - mean) / std
        episode = torch.repeat_interleave(
            torch.arange(len(ref_eps)), torch.tensor([len(e) for e in ref_eps])
        )
        within = torch.cdist(z, z).masked_fill_(episode[:, None] == episode[None, :], torch.inf)
        radius = within.min(1).values.quantile(self.support_quantile)
        out = []
        for e in c.episodes[n:]:
            near = torch.cdist((e[:, :o].double() - mean) / std, z) <= radius
            if self.support_episodes == 1:
                out.append(near.any(1))
                continue
            visits = torch.zeros(len(e), len(ref_eps), dtype=torch.long)
            visits.index_add_(1, episode, near.long())  # near observations per ref episode
            out.append((visits > 0).sum(1) >= self.support_episodes)
        return out

    def _score(
        self,
        weights: dict[str, torch.Tensor],
        c: RescoredState,
        pair_mask: list[torch.Tensor] | None = None,
    ) -> list[torch.Tensor | None]:
        """Each recorded episode's gated mean under ``weights`` (None: too few gated).

        ``pair_mask`` (the support gate's) further gates the last two episodes.
        """
        model = self.model
        assert model is not None
        scorer, of = self.__dict__["_scorer"], self.__dict__.get("_scorer_of")
        if scorer is None or of is not model:  # a copy of the armed model's module
            scorer = copy.deepcopy(model).requires_grad_(False)
            self.__dict__["_scorer"], self.__dict__["_scorer_of"] = scorer, model
        scorer.load_state_dict(weights)
        rows = torch.cat(c.episodes).to(scorer.in_mean.device)
        o = c.obs_dim
        a = rows.shape[-1] - 2 * o - 1
        residual, novelty = residual_evidence(
            scorer, rows[:, :o], rows[:, o : o + a], rows[:, o + a : -1], rows[:, -1:]
        )
        masks: list[torch.Tensor | None] = [None] * len(c.episodes)
        if pair_mask is not None:
            masks[-2:] = pair_mask
        sizes = [len(e) for e in c.episodes]
        per: list[tuple[torch.Tensor, torch.Tensor, bool]] = []
        for r, nov, mask in zip(
            residual.double().split(sizes), novelty.split(sizes), masks, strict=True
        ):
            gated = nov < self.gate
            ok = float(gated.double().mean()) >= self.min_share
            if mask is not None:  # the support gate, with its own (smaller) share
                gated = gated & mask.to(gated.device)
                ok = ok and float(gated.double().mean()) >= self.support_min_share
            ok = ok and bool(gated.any()) and bool(r[gated].isfinite().all())
            per.append((r, gated, ok))
        if self.match_neighbours is None:
            return [r[gated].mean(0) if ok else None for r, gated, ok in per]
        return self._matched(rows[:, : o + a].double().split(sizes), per)

    def _matched(
        self,
        inputs: tuple[torch.Tensor, ...],
        per: list[tuple[torch.Tensor, torch.Tensor, bool]],
    ) -> list[torch.Tensor | None]:
        """Each episode's mean matched residual (None: too few gated; module docstring).

        ``inputs`` are the episodes' (observation, action) rows, ``per`` their residuals,
        gates and whether they carry evidence. The pool is every ``match_stride``-th
        gated transition of the reference episodes with evidence; an episode's
        transitions are matched with the pool's transitions of other episodes only.
        """
        assert self.match_neighbours is not None
        n = self.calibration_episodes
        pool_x, pool_r, pool_e = [], [], []
        for e, ((r, gated, ok), x) in enumerate(zip(per[:n], inputs[:n], strict=True)):
            if ok:
                idx = gated.nonzero().squeeze(-1)[:: self.match_stride]
                pool_x.append(x[idx])
                pool_r.append(r[idx])
                pool_e.append(torch.full((len(idx),), e, device=idx.device))
        if not pool_x:
            return [None] * len(per)
        px, pr, pe = torch.cat(pool_x), torch.cat(pool_r), torch.cat(pool_e)
        mean, std = px.mean(0), px.std(0).clamp_min(1e-6)
        pz = (px - mean) / std
        out: list[torch.Tensor | None] = []
        for e, ((r, gated, ok), x) in enumerate(zip(per, inputs, strict=True)):
            others = int((pe != e).sum())
            if not ok or others == 0:
                out.append(None)
                continue
            d = torch.cdist((x[gated] - mean) / std, pz)
            d[:, pe == e] = torch.inf  # its own transitions are not its neighbours
            nn = d.topk(min(self.match_neighbours, others), largest=False).indices
            out.append((r[gated] - pr[nn].mean(1)).mean(0))
        return out

    def _decide(self, c: RescoredState) -> bool:
        """The persistence rule on the last two recorded episodes (module docstring)."""
        assert c.pair_weights is not None
        pair_mask = None if self.support_quantile is None else self._in_support(c)
        if pair_mask is not None:
            c.support = min(float(m.double().mean()) for m in pair_mask)
        scored = self._score(c.pair_weights, c, pair_mask)
        reference = [m for m in scored[: self.calibration_episodes] if m is not None]
        a, b = scored[-2], scored[-1]
        if a is None or b is None or len(reference) < self.min_reference:
            c.statistic = 0.0
            return False
        c.decisions += 1
        ref = torch.stack(reference)
        mean, std = ref.mean(0), ref.std(0).clamp_min(1e-3)
        ua, ub = (a - mean) / std, (b - mean) / std
        both = torch.where(ua * ub > 0, torch.minimum(ua.abs(), ub.abs()), torch.zeros_like(ua))
        c.statistic = c.last_decision = float(both.max())
        calibrating = len(c.recent) < self.calibration_decisions
        c.threshold = self._bar(c)
        if self.calibration_decisions:
            c.recent = [*c.recent, c.statistic][-self.calibration_decisions :]
        return not calibrating and c.statistic > c.threshold

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        n = env_count(tensordict_reset)
        self.envs.resize(n, type(self).__name__)
        for c, reset in zip(self.envs, reset_mask(tensordict, n), strict=True):
            if reset:
                c.current, c.started, c.recording = [], False, False
        return self._write(tensordict_reset, [False] * n, [c.statistic for c in self.envs])

    @torch.no_grad()
    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        n = env_count(next_tensordict)
        self.envs.resize(n, type(self).__name__)
        rows = torch.cat(  # on the CPU, as the env emits them (not via the model's device)
            [
                tensordict.get(keys.OBSERVATION).reshape(n, -1),
                tensordict.get(keys.ACTION).reshape(n, -1),
                next_tensordict.get(keys.OBSERVATION).reshape(n, -1),
                next_tensordict.get(keys.REWARD).reshape(n, -1),
            ],
            -1,
        ).to("cpu", torch.float32)
        obs_dim = tensordict.get(keys.OBSERVATION).reshape(n, -1).shape[-1]
        done = next_tensordict.get(keys.DONE, None)
        ends = [False] * n if done is None else done.reshape(n, -1).any(-1).tolist()
        flags, scores = [], []
        for i, (c, end) in enumerate(zip(self.envs, ends, strict=True)):
            if not c.started:  # the episode's first step: the model as it begins it
                c.started = True
                c.recording = self.model is not None
                if self.model is not None:
                    c.pending_weights, c.obs_dim = _weights(self.model), obs_dim
            if c.recording and bool(rows[i].isfinite().all()):
                c.current.append(rows[i])
            flag = False
            if end:
                if c.recording and c.current:
                    c.episodes = [*c.episodes, torch.stack(c.current)]
                    c.episodes = c.episodes[-(self.calibration_episodes + 2) :]
                    c.seen += 1
                    # the pair (the last two recorded) is scored by the copy of its first
                    # episode's start; then this episode's start copy is the next pair's
                    if len(c.episodes) >= self.calibration_episodes + 2 and c.pair_weights:
                        flag = self._decide(c)
                    c.pair_weights, c.pending_weights = c.pending_weights, None
                c.current, c.started, c.recording = [], False, False
            flags.append(flag)
            scores.append(c.statistic)
            if flag:  # the alarm's statistic is written; then it waits to recalibrate
                c.alarms.append(c.seen)
                c.forget()
        return self._write(next_tensordict, flags, scores)
