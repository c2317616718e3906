"""SAC on TorchRL: learns a small task; MBPO rollouts start in D_real and obey done rules."""

from pathlib import Path

import pytest
import torch
from tensordict import TensorDict

from fastslow import keys
from fastslow.config import load_config
from fastslow.experiments import read_metrics, run_experiment
from fastslow.models import GaussianEnsemble
from fastslow.sac import SACUpdate, branch_rollouts, done_fn_for, make_sac

PENDULUM = [
    "env.name=Pendulum-v1",
    "env.max_episode_steps=200",
    "agent.kind=sac",
    "agent.eval_episodes=3",
    "agent.random_steps=400",
    "sac.hidden_size=64",
    "sac.batch_size=128",
    "sac.learning_rate=1e-3",
]


def learn_pendulum(root: str, tmp_path: Path, *extra: str) -> list[float]:
    """Model-free SAC on Pendulum-v1 for 4,000 steps: its evaluation returns."""
    cfg = load_config(
        f"{root}/recipes/quickstart_scratch.yaml",
        [
            *PENDULUM,
            "env.shifts=[]",
            "agent.total_steps=4000",
            "agent.eval_every=1000",
            "sac.model_based=false",
            "sac.updates_per_step=1",
            f"logging.root_dir={tmp_path}",
            "logging.progress=false",
            *extra,
        ],
    )
    result = run_experiment(cfg, recipe="sac.yaml")
    return [
        r["eval/return_mean"] for r in read_metrics(result.run_dir.path) if "eval/return_mean" in r
    ]


def test_model_free_sac_learns_pendulum(root: str, tmp_path: Path) -> None:
    evals = learn_pendulum(root, tmp_path)
    # measured: -1272 at the start, -475 after 4,000 steps; random actions -1082 +- 214
    assert evals[-1] > -800, evals
    assert evals[-1] > evals[0] + 400


def test_mbpo_agent_runs_and_fills_d_art(root: str, tmp_path: Path) -> None:
    cfg = load_config(
        f"{root}/recipes/quickstart_scratch.yaml",
        [
            *PENDULUM,
            "env.shifts=[]",
            "agent.total_steps=600",
            "agent.eval_every=600",
            "agent.eval_episodes=1",
            "agent.random_steps=200",
            "sac.updates_per_step=1",
            "sac.rollout_length=4",
            "sac.rollouts_initial=400",
            "sac.rollouts_per_epoch=200",
            "sac.real_ratio=0.25",
            "model.max_epochs=5",
            "model.hidden_size=32",
            "model.ensemble_size=3",
            "model.num_elites=2",
            f"logging.root_dir={tmp_path}",
            "logging.progress=false",
        ],
    )
    result = run_experiment(cfg, recipe="mbpo.yaml")
    rows = read_metrics(result.run_dir.path)
    rollouts = [r["mbpo/rollout_transitions"] for r in rows if "mbpo/rollout_transitions" in r]
    assert rollouts == [400, 200, 200]  # initial, then per epoch (no terminations)
    assert any("sac/loss_qvalue" in r for r in rows)
    assert result.run_dir.status() == "finished"


def test_branch_rollouts_start_in_d_real_and_have_the_declared_shape() -> None:
    model = GaussianEnsemble(4, 1, members=3, elites=2, hidden_size=8)
    d_real = torch.randn(50, 4)
    idx = torch.randint(50, (10,))
    td = branch_rollouts(model, lambda o: torch.zeros(o.shape[0], 1), d_real[idx], length=6)
    assert td.shape == (60,)
    first = td[keys.OBSERVATION].reshape(6, 10, 4)[0]
    assert torch.equal(first, d_real[idx])  # rollouts start at real states
    assert torch.equal(
        td[keys.OBSERVATION].reshape(6, 10, 4)[1:],
        td[keys.NEXT, keys.OBSERVATION].reshape(6, 10, 4)[:-1],
    )
    assert set(td.keys(True, True)) >= {
        keys.OBSERVATION,
        keys.ACTION,
        (keys.NEXT, keys.REWARD),
        (keys.NEXT, keys.TERMINATED),
        (keys.NEXT, keys.DONE),
    }


def test_branch_rollouts_obey_the_done_function() -> None:
    model = GaussianEnsemble(4, 1, members=2, elites=2, hidden_size=8)
    with torch.no_grad():  # a model that moves the pole angle (obs[1]) by +0.1 per step
        for layer in [*model.layers, model.head]:
            layer.weight.zero_()
            layer.bias.zero_()
        model.head.bias[:, 0, 1] = 0.1
        model.head.bias[:, 0, model.out_dim :] = -20.0  # log-variance at its floor
    done = done_fn_for("InvertedPendulum-v5")
    start = torch.zeros(5, 4)
    start[:, 1] = torch.tensor([0.02, 0.07, 0.12, 0.17, 0.3])
    td = branch_rollouts(model, lambda o: torch.zeros(o.shape[0], 1), start, length=5, done_fn=done)
    term = td[keys.NEXT, keys.TERMINATED].squeeze(-1)
    nxt = td[keys.NEXT, keys.OBSERVATION][:, 1]
    assert torch.equal(term, nxt.abs() > 0.2)
    # each rollout stops right after its first termination: 2, 2, 1, 1, 1 steps
    assert td.shape[0] == 2 + 2 + 1 + 1 + 1
    assert int(term.sum()) == 5
    assert not done_fn_for("HalfCheetah-v5")(torch.full((3, 17), 1e3)).any()
    with pytest.raises(KeyError, match="done function"):
        done_fn_for("Ant-v5")


def test_sac_update_stops_on_non_finite_loss() -> None:
    sac = make_sac(3, -torch.ones(1), torch.ones(1), hidden_size=8)
    update = SACUpdate(sac)
    batch = TensorDict(
        {
            keys.OBSERVATION: torch.randn(4, 3),
            keys.ACTION: torch.rand(4, 1),
            keys.NEXT: {
                keys.OBSERVATION: torch.randn(4, 3),
                keys.REWARD: torch.full((4, 1), float("nan")),
                keys.DONE: torch.zeros(4, 1, dtype=torch.bool),
                keys.TERMINATED: torch.zeros(4, 1, dtype=torch.bool),
            },
        },
        [4],
    )
    before = [p.clone() for p in sac.loss.parameters()]
    with pytest.raises(FloatingPointError, match="loss_qvalue at update 0"):
        update(batch)
    assert all(torch.equal(a, b) for a, b in zip(before, sac.loss.parameters(), strict=True))


#: Small model and SAC networks for fastslow/PointMass-v0 (shared with test_fast_slow).
POINT_MASS_NETS = [
    "model.hidden_size=64",
    "model.ensemble_size=5",
    "model.num_elites=3",
    "model.max_epochs=20",
    "sac.hidden_size=64",
    "sac.batch_size=128",
]

POINT_MASS = [
    "env.name=fastslow/PointMass-v0",
    "env.max_episode_steps=50",
    "env.shifts=[]",
    "agent.total_steps=800",
    "agent.random_steps=200",
    "agent.eval_every=800",
    "agent.eval_episodes=5",
    *POINT_MASS_NETS,
    "sac.learning_rate=1e-3",
    "sac.updates_per_step=5",
    "sac.rollout_length=1",
    "sac.rollouts_initial=2000",
    "sac.rollouts_per_epoch=1000",
    "sac.real_ratio=0.05",
    "checkpoint.every=0",
    "logging.progress=false",
]


def test_mbpo_sac_on_a_learned_point_mass_beats_random(root: str, tmp_path: Path) -> None:
    """3,000 SAC updates on model rollouts (5 % real data) after 800 real steps."""

    def final_eval(*extra: str) -> float:
        cfg = load_config(
            f"{root}/recipes/quickstart_scratch.yaml",
            [*POINT_MASS, f"logging.root_dir={tmp_path}", *extra],
        )
        rows = read_metrics(run_experiment(cfg).run_dir.path)
        return [r["eval/return_mean"] for r in rows if "eval/return_mean" in r][-1]

    random = final_eval("agent.kind=random")
    mbpo = final_eval("agent.kind=sac", "sac.model_based=true")
    # measured: random -242, MBPO -76 (seed 0) and -29 (seed 1); holding the mass at
    # the origin is 0, lying at the wall about -450
    assert random < -200
    assert mbpo > -150 and mbpo > random + 100
