"""bfloat16 autocast of the SAC update and the model fit (``sac.precision``, ``model.precision``).

What must hold: the output layers and every loss stay float32; the bfloat16 losses and
gradients track float32's on the same parameters and batch; a model still fits a known
system; SAC still learns Pendulum and MBPO still beats random on the point mass, at the
float32 tests' thresholds; the option fails at config time where it cannot apply.
"""

from pathlib import Path

import pytest
import torch
from test_models import fit, linear
from test_sac import POINT_MASS, learn_pendulum

from fastslow import keys
from fastslow.bench.sac import ACT, OBS, _batch
from fastslow.config import ConfigError, load_config
from fastslow.experiments import read_metrics, run_experiment
from fastslow.models import GaussianEnsemble
from fastslow.sac import SACUpdate, make_sac
from fastslow.sac.plain import float32_linear

BF16 = torch.autocast("cpu", dtype=torch.bfloat16)


def _losses_and_grads(sac, batch, autocast: bool):
    torch.manual_seed(1)  # the same TanhNormal draws on both sides
    for p in sac.loss.parameters():
        p.grad = None
    args = (
        batch[keys.OBSERVATION],
        batch[keys.ACTION],
        batch[keys.NEXT, keys.REWARD],
        batch[keys.NEXT, keys.OBSERVATION],
        batch[keys.NEXT, keys.TERMINATED],
    )
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=autocast):
        out = sac.loss.losses(*args)
        q = sac.loss._q(sac.loss._critics(sac.loss.qvalue_network_params), *args[:2])
    (out[0] + out[1] + out[2]).backward()
    grads = {n: p.grad.clone() for n, p in sac.loss.named_parameters() if p.grad is not None}
    return out, q, grads


def test_bf16_sac_losses_and_gradients_track_float32_and_outputs_stay_float32() -> None:
    torch.manual_seed(0)
    sac = make_sac(OBS, -torch.ones(ACT), torch.ones(ACT))  # HalfCheetah sizes, 256 units
    batch = _batch()
    batch[keys.NEXT, keys.TERMINATED][::7] = True  # some terminal transitions
    out32, q32, g32 = _losses_and_grads(sac, batch, autocast=False)
    out16, q16, g16 = _losses_and_grads(sac, batch, autocast=True)
    assert q16.dtype == torch.float32 and all(o.dtype == torch.float32 for o in out16)
    for a, b in zip(out32[:5], out16[:5], strict=True):
        # measured at most 2.4e-5 relative (2026-12-24, AMD EPYC with avx512_bf16)
        assert (a - b).abs() <= 2e-3 * a.abs().clamp_min(1e-3), (a, b)
    assert not torch.equal(q32, q16)  # the hidden layers did run in bfloat16
    assert (q32 - q16).abs().max() < 2e-2 * q32.abs().max()
    for name, g in g32.items():
        cos = torch.nn.functional.cosine_similarity(g.flatten(), g16[name].flatten(), 0)
        assert cos > 0.99, (name, float(cos))  # measured >= 0.998


def _mixed(x: torch.Tensor, layers, act=torch.relu) -> torch.Tensor:
    """A plain MLP by hand: first and last layers float32, the ones between bfloat16."""
    for i, (w, b) in enumerate(layers):
        edge = i in (0, len(layers) - 1)
        x = x.float() if edge else x.bfloat16()
        x = torch.nn.functional.linear(x, w if edge else w.bfloat16(), b if edge else b.bfloat16())
        if i < len(layers) - 1:
            x = act(x)
    return x


def test_bf16_runs_exactly_the_hidden_to_hidden_layers_in_bfloat16() -> None:
    torch.manual_seed(0)
    sac = make_sac(OBS, -torch.ones(ACT), torch.ones(ACT), hidden_size=64)
    loss, obs, act = sac.loss, torch.randn(32, OBS) * 20, torch.rand(32, ACT) * 2 - 1
    with torch.no_grad():
        critics = loss._critics(loss.qvalue_network_params)
        with BF16:
            q = loss._q(critics, obs, act)
            loc, scale = loss._actor_fn(obs)
        for k in range(2):  # each critic by hand
            ref = _mixed(torch.cat([obs, act], -1), [(w[k], b[k]) for w, b in critics])
            torch.testing.assert_close(q[k], ref.squeeze(-1), rtol=0, atol=1e-4)
        mlp = loss._actor_net[0]
        linears = [m for m in mlp if isinstance(m, torch.nn.Linear)]
        ref = _mixed(obs, [(m.weight, m.bias) for m in linears])
        torch.testing.assert_close(loc, ref.chunk(2, -1)[0], rtol=0, atol=1e-4)
        # and they are not the float32 values: the hidden layer did run in bfloat16
        assert not torch.allclose(q, loss._q(critics, obs, act), rtol=0, atol=1e-6)
    assert q.dtype == loc.dtype == scale.dtype == torch.float32


def test_a_non_plain_actor_runs_in_float32_under_autocast() -> None:
    torch.manual_seed(0)
    sac = make_sac(OBS, -torch.ones(ACT), torch.ones(ACT), hidden_size=32)
    actor = sac.loss._actor_fn
    handle = actor.net.register_forward_hook(lambda *_: None)  # off the plain path
    try:
        obs = torch.randn(8, OBS)
        with BF16:
            loc, scale = actor(obs)
        ref_loc, ref_scale = actor.net(obs)
        assert loc.dtype == torch.float32 and torch.equal(loc, ref_loc)
        assert torch.equal(scale, ref_scale)
    finally:
        handle.remove()


def test_float32_linear_is_f_linear_without_autocast_and_float32_under_it() -> None:
    x, w, b = torch.randn(5, 8), torch.randn(3, 8), torch.randn(3)
    assert torch.equal(float32_linear(x, w, b), torch.nn.functional.linear(x, w, b))
    with BF16:
        assert torch.nn.functional.linear(x, w, b).dtype == torch.bfloat16
        assert float32_linear(x.bfloat16(), w, b).dtype == torch.float32


def test_bf16_update_steps_float32_parameters() -> None:
    torch.manual_seed(0)
    sac = make_sac(OBS, -torch.ones(ACT), torch.ones(ACT), hidden_size=32)
    update = SACUpdate(sac, autocast=torch.bfloat16)
    before = [p.detach().clone() for p in sac.loss.parameters()]
    metrics = update(_batch())
    assert all(p.dtype == torch.float32 for p in sac.loss.parameters())
    assert all(not torch.equal(a, p) for a, p in zip(before, sac.loss.parameters(), strict=True))
    assert all(torch.isfinite(torch.tensor(v)) for v in metrics.values())


def test_bf16_refuses_the_torchrl_loss_and_other_dtypes(root: str) -> None:
    sac = make_sac(OBS, -torch.ones(ACT), torch.ones(ACT), hidden_size=16, loss="torchrl")
    with pytest.raises(ValueError, match="autocast needs FastSACLoss"):
        SACUpdate(sac, autocast=torch.bfloat16)
    with pytest.raises(ValueError, match=r"autocast must be None or torch\.bfloat16"):
        SACUpdate(make_sac(3, -torch.ones(1), torch.ones(1)), autocast=torch.float16)
    with pytest.raises(ConfigError, match=r"sac\.precision.*sac\.loss: fast"):
        load_config(
            f"{root}/recipes/quickstart.yaml", ["sac.precision=bfloat16", "sac.loss=torchrl"]
        )
    with pytest.raises(ConfigError, match=r"model\.precision.*'float32', 'bfloat16'"):
        load_config(f"{root}/recipes/quickstart.yaml", ["model.precision=float16"])
    # one hidden layer: no hidden-to-hidden GEMM, so the option would do nothing
    with pytest.raises(ConfigError, match=r"sac\.precision.*sac\.hidden_layers: 1"):
        load_config(
            f"{root}/recipes/quickstart.yaml", ["sac.precision=bfloat16", "sac.hidden_layers=1"]
        )
    shallow = make_sac(OBS, -torch.ones(ACT), torch.ones(ACT), hidden_size=16, hidden_layers=1)
    with pytest.raises(ValueError, match="at least 3 each"):
        SACUpdate(shallow, autocast=torch.bfloat16)


def test_bf16_model_fit_trains_under_autocast_and_fits_a_known_linear_system(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    seen: list[tuple[bool, bool]] = []  # (grad enabled, autocast enabled) per forward
    forward = GaussianEnsemble.forward

    def spy(self, x, *args, **kw):
        seen.append((torch.is_grad_enabled(), torch.is_autocast_enabled("cpu")))
        return forward(self, x, *args, **kw)

    monkeypatch.setattr(GaussianEnsemble, "forward", spy)
    model, _ = fit(linear(4000), autocast=torch.bfloat16)
    monkeypatch.undo()
    # every training minibatch under the autocast, every holdout score in float32
    assert {a for g, a in seen if g} == {True} and {a for g, a in seen if not g} == {False}
    test = linear(1000, seed=1)
    nxt, rew = model.predict(test[keys.OBSERVATION], test[keys.ACTION], mode="mean")
    state_rmse = (nxt - test[keys.NEXT, keys.OBSERVATION]).pow(2).mean().sqrt()
    reward_rmse = (rew - test[keys.NEXT, keys.REWARD]).pow(2).mean().sqrt()
    # the float32 test's thresholds (test_models.test_fits_a_known_linear_system)
    assert state_rmse < 0.01, state_rmse
    assert reward_rmse < 0.15, reward_rmse
    with BF16:
        mean, logvar = model(torch.randn(model.members, 4, model.in_dim))
    assert mean.dtype == logvar.dtype == torch.float32


def test_model_free_sac_learns_pendulum_in_bfloat16(root: str, tmp_path: Path) -> None:
    evals = learn_pendulum(root, tmp_path, "sac.precision=bfloat16")
    # the float32 test's thresholds (test_sac.test_model_free_sac_learns_pendulum)
    assert evals[-1] > -800, evals
    assert evals[-1] > evals[0] + 400


def test_mbpo_on_the_point_mass_beats_random_with_both_in_bfloat16(
    root: str, tmp_path: Path
) -> None:
    cfg = load_config(
        f"{root}/recipes/quickstart_scratch.yaml",
        [
            *POINT_MASS,
            f"logging.root_dir={tmp_path}",
            "agent.kind=sac",
            "sac.model_based=true",
            "sac.precision=bfloat16",
            "model.precision=bfloat16",
        ],
    )
    rows = read_metrics(run_experiment(cfg).run_dir.path)
    mbpo = [r["eval/return_mean"] for r in rows if "eval/return_mean" in r][-1]
    # the float32 test's thresholds (random reads -242 there)
    assert mbpo > -150, mbpo


@pytest.mark.parametrize(
    ("overrides", "agent", "label"),
    [
        ([], "sac", "SAC"),
        (["sac.precision=bfloat16"], "sac_bf16_sac", "SAC, bf16 SAC update"),
        (["model.precision=bfloat16"], "sac_bf16_model", "SAC, bf16 model fit"),
        (
            ["sac.precision=bfloat16", "model.precision=bfloat16"],
            "sac_bf16",
            "SAC, bf16 SAC update and model fit",
        ),
        # model-free SAC fits no model: its model.precision is not in its name
        (
            ["sac.model_based=false", "model.precision=bfloat16"],
            "sac_model_free",
            "SAC, model-free",
        ),
    ],
)
def test_figure_data_names_bf16_runs_and_reads_them_back(
    root: str, tmp_path: Path, overrides: list[str], agent: str, label: str
) -> None:
    from fastslow.experiments.data import agent_id, read_data, write_data
    from fastslow.experiments.figures import RunInfo, _agent_label

    cfg = load_config(f"{root}/recipes/paper/fig5_sac_cpu.yaml", overrides)
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "run.json").write_text('{"recipe": "recipes/paper/fig5_sac_cpu.yaml"}')
    assert _agent_label(run_dir, cfg) == label
    rows = [{"step": 2500, "eval/return_mean": 1.5, "agent/mode": "fast"}]
    run = RunInfo(path=run_dir, cfg=cfg, agent=label, gravity=9.81, change=None, rows=rows)
    assert agent_id(run, 5) == agent
    back = read_data(write_data([run], 5, tmp_path / "data.csv", name="precision_cpu"))[0]
    assert agent_id(back, 5) == agent and back.agent == label
