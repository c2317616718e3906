"""End-to-end peers: model-free SAC on HalfCheetah-v5, ours vs TorchRL's and SB3's loops.

Opt-in group (``fastslow bench --only peers``; its packages, from a clone: ``pip install
-e '.[peers]'``). Three trainings of model-free SAC on HalfCheetah-v5 with
250-step episodes, one after the other in one process at the suite's thread count,
the same budget (:data:`STEPS` real steps: :data:`RANDOM` uniform-random ones, then one
SAC update per real step) and the hyperparameters they share (two hidden layers of
256, Adam 3e-4, batch 256, gamma 0.99, Polyak 0.005, initial alpha 1, target entropy
``-dim(A)``):

- **ours**: ``recipes/sac_halfcheetah_50k.yaml`` with ``sac.model_based=false
  sac.updates_per_step=1`` and the budget above, through :func:`run_experiment` (as
  ``fastslow run`` runs it: its run directory, metrics file and checkpoints included).
  Its own final evaluation is subtracted from its wall clock.
- **TorchRL sota** (:func:`train_torchrl_sota`): TorchRL's
  ``sota-implementations/sac/sac.py`` and its ``utils.py`` re-written in one function
  with their config (``config.yaml``): ``GymEnv`` + ``InitTracker``, ``StepCounter``,
  ``DoubleToFloat``, ``RewardSum``; ``Collector`` with ``frames_per_batch=1000`` and
  ``utd_ratio=1`` (1,000 updates after each 1,000 frames); ``TensorDictReplayBuffer`` on
  ``LazyTensorStorage`` with ``prefetch=3``; ``SACLoss`` (l2, target critics only);
  ``SoftUpdate(eps=0.995)``; three Adam optimizers grouped, one backward of the summed
  losses; eager. Adapted in the budget (:data:`STEPS`, ``init_random_frames`` =
  :data:`RANDOM`), the episode length (250) and one env instead of the script's
  ``ParallelEnv`` of 8 (one process, one thread, as the other two); no logger, no
  periodic evaluation.
- **SB3** (:func:`train_sb3`): Stable-Baselines3 ``SAC("MlpPolicy", env)`` with its
  defaults except ``learning_starts`` = :data:`RANDOM` (the shared burn-in).

A fourth training, after those three, is ours again with ``sac.precision=bfloat16``
(``peers/sb3_bf16_wall``, ``peers/sb3_bf16_return``, against the same SB3 run): the
option pays only on a CPU with bfloat16 units (the report's ``cpu``), and changes the
numerics, so it is reported beside the default, not instead of it.

Each ratio compares timings taken in this run. The final return of the two peers is
scored by :func:`evaluate_actions` (10 deterministic episodes of 250 steps on a fresh
``gymnasium`` env, seeds 10_000 + i); ours by its own final evaluation, the same
protocol (10 deterministic episodes of 250 steps).
"""

from __future__ import annotations

import math
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from fastslow.bench.common import Result

__all__ = [
    "RANDOM",
    "STEPS",
    "evaluate_actions",
    "run",
    "train_ours",
    "train_sb3",
    "train_torchrl_sota",
]

ENV, EPISODE = "HalfCheetah-v5", 250
#: Real steps per training, and the uniform-random burn-in among them.
STEPS, RANDOM = 15_000, 5_000
QUICK_STEPS, QUICK_RANDOM = 500, 250
EVAL_EPISODES, QUICK_EVAL_EPISODES = 10, 1


@dataclass(frozen=True)
class PeerRun:
    """One training's outcome.

    Attributes:
        wall_s: Wall clock of the training (construction included, evaluation not).
        eval_return: Final evaluation return.
        updates: SAC updates made (``None`` where the trainer does not count them).
        update_s: Seconds spent in SAC updates, batch draws included (ours only: its
            ``time/sac_update_s``).
        precision: The SAC update's precision (ours: its resolved ``sac.precision``).
    """

    wall_s: float
    eval_return: float
    updates: int | None
    update_s: float | None = None
    precision: str = "float32"


def evaluate_actions(
    act: Callable[[np.ndarray], np.ndarray], episodes: int = EVAL_EPISODES
) -> float:
    """Mean undiscounted return of ``act`` over ``episodes`` episodes of 250 steps.

    Args:
        act: Deterministic policy, observation array ``[17]`` to action array ``[6]``.
        episodes: Episodes (reset seeds ``10_000 + i``).

    Returns:
        The mean return.
    """
    env = gym.make(ENV, max_episode_steps=EPISODE)
    total = 0.0
    for i in range(episodes):
        obs, _ = env.reset(seed=10_000 + i)
        done = False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(act(obs))
            total += float(reward)
            done = terminated or truncated
    env.close()
    return total / episodes


def train_torchrl_sota(
    steps: int, random_steps: int, seed: int = 0, episodes: int = EVAL_EPISODES
) -> PeerRun:
    """TorchRL's published SAC training loop (see the module docstring), model-free.

    One change beyond budget and episode length, for equal work: the script also
    trains after the batch that completes the burn-in (``collected_frames >=
    init_random_frames``), 1,000 updates more than the other two do; here training
    starts with the batch after it: ``steps - random_steps`` updates, as SB3 makes. Ours
    also trains on the batch that ends its burn-in (one episode's updates more: 10,250
    against 10,000 at the full budget); the report records every count.

    Args:
        steps: Real steps (``collector.total_frames``).
        random_steps: ``collector.init_random_frames``.
        seed: ``env.seed`` (torch, numpy, env and collector).
        episodes: Evaluation episodes.

    Returns:
        The wall clock of the training loop, the final return and the updates made.
    """
    from tensordict.nn import InteractionType, TensorDictModule
    from tensordict.nn.distributions import NormalParamExtractor
    from torch import nn
    from torchrl.collectors import Collector
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
    from torchrl.envs import Compose, DoubleToFloat, TransformedEnv
    from torchrl.envs.libs.gym import GymEnv
    from torchrl.envs.transforms import InitTracker, RewardSum, StepCounter
    from torchrl.envs.utils import ExplorationType, set_exploration_type
    from torchrl.modules import MLP, ProbabilisticActor, TanhNormal, ValueOperator
    from torchrl.objectives import SoftUpdate, group_optimizers
    from torchrl.objectives.sac import SACLoss

    start = time.perf_counter()
    torch.manual_seed(seed)
    np.random.seed(seed)
    env = TransformedEnv(
        GymEnv(ENV), Compose(InitTracker(), StepCounter(EPISODE), DoubleToFloat(), RewardSum())
    )
    env.set_seed(seed)
    spec = env.action_spec_unbatched
    actor_net = nn.Sequential(
        MLP(num_cells=[256, 256], out_features=2 * spec.shape[-1], activation_class=nn.ReLU),
        NormalParamExtractor(scale_mapping="biased_softplus_1.0", scale_lb=0.1),
    )
    actor = ProbabilisticActor(
        spec=spec,
        in_keys=["loc", "scale"],
        module=TensorDictModule(actor_net, in_keys=["observation"], out_keys=["loc", "scale"]),
        distribution_class=TanhNormal,
        distribution_kwargs={"low": spec.space.low, "high": spec.space.high, "tanh_loc": False},
        default_interaction_type=InteractionType.RANDOM,
        return_log_prob=False,
    )
    qvalue = ValueOperator(
        in_keys=["action", "observation"],
        module=MLP(num_cells=[256, 256], out_features=1, activation_class=nn.ReLU),
    )
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
        td = env.fake_tensordict()
        actor(td)
        qvalue(td)
    loss = SACLoss(
        actor_network=actor,
        qvalue_network=qvalue,
        num_qvalue_nets=2,
        loss_function="l2",
        delay_actor=False,
        delay_qvalue=True,
        alpha_init=1.0,
    )
    loss.make_value_estimator(gamma=0.99)
    target = SoftUpdate(loss, eps=0.995)
    collector = Collector(
        env,
        actor,
        init_random_frames=random_steps,
        frames_per_batch=math.gcd(1000, steps, random_steps),
        total_frames=steps,
        device="cpu",
    )
    collector.set_seed(seed)
    buffer = TensorDictReplayBuffer(
        pin_memory=False, prefetch=3, storage=LazyTensorStorage(1_000_000), batch_size=256
    )
    optimizer = group_optimizers(  # the script's optim: lr 3e-4, weight decay 0, eps 1e-8
        torch.optim.Adam(loss.actor_network_params.flatten_keys().values(), lr=3e-4, eps=1e-8),
        torch.optim.Adam(loss.qvalue_network_params.flatten_keys().values(), lr=3e-4, eps=1e-8),
        torch.optim.Adam([loss.log_alpha], lr=3e-4),
    )

    def update(batch: Any) -> None:
        out = loss(batch)
        (out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]).sum().backward()
        optimizer.step()
        optimizer.zero_grad(set_to_none=True)
        target.step()

    frames = updates = 0
    for data in collector:
        buffer.extend(data.reshape(-1))
        frames += data.numel()
        if frames > random_steps:
            for _ in range(data.numel()):  # utd_ratio 1
                update(buffer.sample())
                updates += 1
    collector.shutdown()
    wall = time.perf_counter() - start
    env.close()

    def act(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            td = actor(env.fake_tensordict().set("observation", torch.as_tensor(obs).float()))
        return td["action"].numpy()

    return PeerRun(wall, evaluate_actions(act, episodes), updates)


def train_sb3(
    steps: int, random_steps: int, seed: int = 0, episodes: int = EVAL_EPISODES
) -> PeerRun:
    """Stable-Baselines3 SAC with its defaults (``learning_starts`` = ``random_steps``).

    Returns:
        The wall clock of construction and ``learn``, the final return, the updates.
    """
    from stable_baselines3 import SAC

    start = time.perf_counter()
    env = gym.make(ENV, max_episode_steps=EPISODE)
    model = SAC("MlpPolicy", env, learning_starts=random_steps, seed=seed, device="cpu", verbose=0)
    model.learn(total_timesteps=steps)
    wall = time.perf_counter() - start
    env.close()
    score = evaluate_actions(lambda obs: model.predict(obs, deterministic=True)[0], episodes)
    return PeerRun(wall, score, int(model._n_updates))


def train_ours(
    steps: int,
    random_steps: int,
    seed: int = 0,
    episodes: int = EVAL_EPISODES,
    extra: tuple[str, ...] = (),
) -> PeerRun:
    """Our model-free SAC through the recipe (see the module docstring).

    Args:
        steps: Real steps.
        random_steps: Uniform-random ones among them.
        seed: ``run.seed``.
        episodes: Final evaluation episodes.
        extra: More recipe overrides (``sac.precision=bfloat16`` for ``peers/sb3_bf16_*``).

    Returns:
        The run's wall clock less its own evaluation, and its final return.
    """
    from fastslow.bench.e2e import _run_recipe, profile, recipes_dir
    from fastslow.config import load_config
    from fastslow.experiments import read_metrics

    overrides = [
        "sac.model_based=false",
        "sac.updates_per_step=1",
        f"agent.total_steps={steps}",
        f"agent.random_steps={random_steps}",
        f"agent.eval_every={steps}",
        f"agent.eval_episodes={episodes}",
        f"run.seed={seed}",
        "checkpoint.every=0",
        *extra,
    ]
    from fastslow.experiments.checkpoint import CheckpointStore

    with tempfile.TemporaryDirectory() as root:
        run_dir = _run_recipe(recipes_dir() / "sac_halfcheetah_50k.yaml", overrides, root)
        prof = profile(run_dir)
        final = [r["eval/return_mean"] for r in read_metrics(run_dir) if "eval/return_mean" in r]
        updates = CheckpointStore(run_dir / "checkpoints").load_latest()["parts"]["learner"]
        precision = load_config(run_dir / "config.yaml").sac.precision
    wall = prof["wall_s"] - prof["seconds"]["eval"]
    return PeerRun(
        wall,
        float(final[-1]),
        int(updates["sac_updates"]),
        prof["seconds"]["sac_updates"],
        precision,
    )


def run(*, quick: bool = False) -> list[Result]:
    """``peers/*``: wall clock, real steps/s and final return, ours vs TorchRL and SB3.

    Also ``peers/sb3_bound``: SB3's wall clock over ours' SAC-update seconds, the
    ceiling of the SB3 ratio while the updates cost what they do; and
    ``peers/sb3_bf16_wall`` / ``peers/sb3_bf16_return``: ours with
    ``sac.precision=bfloat16`` (an option, not the default) against the same SB3 run,
    trained after the other three.
    """
    try:
        import stable_baselines3  # noqa: F401
    except ImportError as exc:  # before any training, not after ten minutes of it
        raise ValueError(
            "benchmark group 'peers' needs Stable-Baselines3: pip install -e '.[peers]'"
        ) from exc
    steps, random_steps = (QUICK_STEPS, QUICK_RANDOM) if quick else (STEPS, RANDOM)
    episodes = QUICK_EVAL_EPISODES if quick else EVAL_EPISODES
    ours = train_ours(steps, random_steps, episodes=episodes)
    peers = {
        "torchrl_sota": train_torchrl_sota(steps, random_steps, episodes=episodes),
        "sb3": train_sb3(steps, random_steps, episodes=episodes),
    }
    labels = {"torchrl_sota": "TorchRL sota-implementations/sac loop", "sb3": "SB3 SAC"}
    out = []
    for name, peer in peers.items():
        note = (
            f"{steps} real steps ({random_steps} random), 1 update per step, seed 0, "
            f"one process at the suite's threads; updates: ours {ours.updates}, "
            f"the peer {peer.updates}"
        )
        speedup = peer.wall_s / ours.wall_s
        out += [
            Result(
                f"peers/{name}_wall",
                "s",
                ours.wall_s,
                peer.wall_s,
                labels[name],
                speedup,
                note=note,
            ),
            Result(
                f"peers/{name}_steps_per_s",
                "steps/s",
                steps / ours.wall_s,
                steps / peer.wall_s,
                labels[name],
                speedup,
                note=note,
            ),
            Result(
                f"peers/{name}_return",
                "return",
                ours.eval_return,
                peer.eval_return,
                labels[name],
                ours.eval_return / peer.eval_return
                if ours.eval_return > 0 and peer.eval_return > 0
                else None,
                note=f"final return, {episodes} deterministic episodes of {EPISODE} steps",
            ),
        ]
    ours16 = train_ours(steps, random_steps, episodes=episodes, extra=("sac.precision=bfloat16",))
    sb3 = peers["sb3"]
    note16 = (
        f"ours with sac.precision={ours16.precision} (SB3 in float32, its only precision); {steps} "
        f"real steps ({random_steps} random), seed 0; updates: ours {ours16.updates}, "
        f"SB3 {sb3.updates}"
    )
    out += [
        Result(
            "peers/sb3_bf16_wall",
            "s",
            ours16.wall_s,
            sb3.wall_s,
            "SB3 SAC",
            sb3.wall_s / ours16.wall_s,
            note=note16,
        ),
        Result(
            "peers/sb3_bf16_return",
            "return",
            ours16.eval_return,
            sb3.eval_return,
            "SB3 SAC",
            ours16.eval_return / sb3.eval_return
            if ours16.eval_return > 0 and sb3.eval_return > 0
            else None,
            note=f"final return, {episodes} deterministic episodes of {EPISODE} steps",
        ),
    ]
    if ours.update_s:  # what bounds the SB3 ratio: ours' updates alone, loop cost zero
        out.append(
            Result(
                "peers/sb3_bound",
                "s",
                ours.update_s,
                sb3.wall_s,
                "SB3 SAC wall clock, against ours' SAC updates alone",
                sb3.wall_s / ours.update_s,
                note=(
                    f"the most ours could be faster than SB3 with its {ours.updates} "
                    "updates (batch draws included) as they are and everything else "
                    "(env, collector, replay writes, logging, start-up) free"
                ),
            )
        )
    return out
