"""Typed recipes: every error path of the loader, overrides, and round trips."""

from pathlib import Path

import pytest
import yaml

from fastslow.cli import main
from fastslow.config import (
    Config,
    ConfigError,
    apply_overrides,
    from_dict,
    load_config,
    to_yaml,
)

RECIPES = sorted(Path(__file__).parent.parent.glob("recipes/**/*.yaml"))


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "recipe.yaml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("recipe", RECIPES, ids=lambda p: p.name)
def test_shipped_recipes_load(recipe: Path) -> None:
    cfg = load_config(recipe)
    assert isinstance(cfg, Config)


def test_defaults_follow_the_paper() -> None:
    cfg = Config()
    assert cfg.env.name == "HalfCheetah-v5"
    assert cfg.env.max_episode_steps == 250
    assert cfg.agent.eval_every == 2500 and cfg.agent.eval_episodes == 10
    assert cfg.agent.random_steps == 7500
    assert (cfg.model.hidden_layers, cfg.model.hidden_size) == (2, 200)
    assert cfg.sac.rollout_length == 10
    assert cfg.logging.wandb.enabled is False and cfg.logging.wandb.mode == "offline"


def test_yaml_roundtrip(tmp_path: Path) -> None:
    cfg = load_config(
        write(tmp_path, "env:\n  shifts:\n    - {at_step: 10, gravity: 3.0}\n"),
        ["run.seed=4", "logging.wandb.tags=[a, b]"],
    )
    again = load_config(write(tmp_path, to_yaml(cfg)))
    assert again == cfg
    assert again.env.shifts[0].gravity == 3.0 and again.logging.wandb.tags == ["a", "b"]


def test_overrides_apply_in_order_and_index_lists(tmp_path: Path) -> None:
    path = write(tmp_path, "env:\n  shifts:\n    - {at_step: 10, gravity: 3.0}\n")
    cfg = load_config(
        path,
        [
            "env.shifts.0.gravity=7",
            "agent.random_steps=500",
            "agent.total_steps=1e4",
            "agent.total_steps=2000",
            "sac.learning_rate=1e-3",
        ],
    )
    assert cfg.env.shifts[0].gravity == 7.0
    assert cfg.agent.total_steps == 2000
    assert cfg.sac.learning_rate == pytest.approx(1e-3)


def test_apply_overrides_leaves_input_untouched() -> None:
    raw = {"agent": {"total_steps": 5}}
    out = apply_overrides(raw, ["agent.total_steps=6", "run.seed=1"])
    assert raw == {"agent": {"total_steps": 5}}
    assert out == {"agent": {"total_steps": 6}, "run": {"seed": 1}}


# ------------------------------------------------------------------- the error paths
ERRORS = [
    # (recipe text, overrides, substrings the one-line message must hold)
    ("agent:\n  totl_steps: 5\n", [], ["agent.totl_steps", "unknown key", "'agent.total_steps'"]),
    ("total_steps: 5\n", [], ["total_steps", "unknown key", "'agent.total_steps'"]),
    ("", ["agent.eval_evry=5"], ["override 'agent.eval_evry=5'", "'agent.eval_every'"]),
    ("agent:\n  total_steps: ten\n", [], ["agent.total_steps", "expected an integer", "'ten'"]),
    ("run:\n  seed: true\n", [], ["run.seed", "expected an integer"]),
    ("logging:\n  progress: 1\n", [], ["logging.progress", "expected a boolean"]),
    ("env:\n  shifts: {at_step: 3}\n", [], ["env.shifts", "expected a list"]),
    ("agent:\n  kind: sack\n", [], ["agent.kind", "one of"]),
    ("agent:\n  total_steps: -5\n", [], ["agent.total_steps", "must be >= 1", "-5"]),
    ("", ["agent.eval_episodes=0"], ["agent.eval_episodes", ">= 1"]),
    ("planner:\n  population: 10\n  elites: 20\n", [], ["planner.elites", "<= planner.population"]),
    ("model:\n  num_elites: 9\n", [], ["model.num_elites", "<= model.ensemble_size"]),
    ("env:\n  shifts:\n    - {at_step: 5, gravity: -1}\n", [], ["env.shifts[0].gravity", "> 0"]),
    ("env:\n  shifts:\n    - {at_step: 5}\n", [], ["env.shifts[0]", "at least one"]),
    (
        "env:\n  shifts:\n    - {at_step: 5, gravity: 3}\n    - {at_step: 5, gravity: 4}\n",
        [],
        ["env.shifts", "increase"],
    ),
    ("env:\n  name: HalfCheetah-v9\n", [], ["env.name", "'HalfCheetah-v5'"]),
    ("model:\n  weight_decay: .nan\n", [], ["model.weight_decay", "finite"]),
    ("run:\n  device: gpu\n", [], ["run.device", "'gpu'"]),
    # a device that is not there fails at load time (it ran on the CPU and exited 0
    # before 2026-12-15); cuda:99 is missing on a GPU machine too
    (
        "",
        ["run.device=cuda:99"],
        ["run.device", "'cuda:99'"],
    ),
    ("agent: [1, 2]\n", [], ["agent", "expected a mapping"]),
    ("- a\n- b\n", [], ["expected a mapping of sections"]),
    ("agent:\n  total_steps: [5\n", [], ["malformed YAML", "recipe.yaml:"]),
    ("", ["agent.total_steps"], ["expected KEY=VALUE"]),
    ("", ["agent..x=1"], ["malformed key"]),
    ("", ["agent.total_steps=[1"], ["not valid YAML"]),
    ("agent:\n  total_steps: 5\n", ["agent.total_steps.x=1"], ["not a mapping"]),
    ("", ["agent.total_steps.x=1"], ["agent.total_steps", "expected an integer"]),
    ("env:\n  shifts: []\n", ["env.shifts.3.gravity=1"], ["list index"]),
    # a key given twice: PyYAML kept the last one silently before
    (
        "agent:\n  kind: sac\nagent:\n  total_steps: 10\n",
        [],
        ["recipe.yaml:3:1", "duplicate key 'agent'", "first given at line 1"],
    ),
    ("model:\n  hidden_size: 10\n  hidden_size: 20\n", [], ["recipe.yaml:3:3", "'hidden_size'"]),
    ("agent: {kind: sac, kind: random}\n", [], ["recipe.yaml:1:20", "duplicate key 'kind'"]),
    # cross-key checks: a budget that ends inside the burn-in, a shift that never happens
    (
        "agent:\n  kind: sac\n  total_steps: 100\n  random_steps: 200\n",
        [],
        ["agent.random_steps", "<= agent.total_steps (100)", "got 200"],
    ),
    (
        "agent: {total_steps: 100, random_steps: 10}\nenv:\n  shifts:\n"
        "    - {at_step: 100, gravity: 3}\n",
        [],
        ["env.shifts[0].at_step", "< agent.total_steps (100)", "never happen"],
    ),
    (
        "agent: {total_steps: 100, random_steps: 10}\n",
        ["env.shifts=[{at_step: 500, gravity: 3}]"],
        ["(override 'env.shifts=[{at_step: 500, gravity: 3}]')", "env.shifts[0].at_step"],
    ),
]


@pytest.mark.parametrize(("text", "overrides", "needles"), ERRORS)
def test_bad_input_gives_one_line_error_naming_file_and_key(
    tmp_path: Path, text: str, overrides: list[str], needles: list[str]
) -> None:
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_config(path, overrides)
    message = str(info.value)
    assert "\n" not in message
    assert str(path) in message
    for needle in needles:
        assert needle in message, message


def test_missing_file_and_directory(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="recipe file not found"):
        load_config(tmp_path / "nope.yaml")
    with pytest.raises(ConfigError, match="is a directory"):
        load_config(tmp_path)


def test_malformed_yaml_names_line(tmp_path: Path) -> None:
    path = write(tmp_path, "agent:\n  total_steps: 5\n bad: [\n")
    with pytest.raises(ConfigError, match=r"recipe\.yaml:\d+:\d+: malformed YAML"):
        load_config(path)


def test_from_dict_names_source() -> None:
    with pytest.raises(ConfigError, match=r"^<mine>: agent\.x: unknown key"):
        from_dict({"agent": {"x": 1}}, source="<mine>")


# ------------------------------------------------------------------------------ CLI
@pytest.mark.parametrize(
    ("text", "args"),
    [
        ("agent:\n  totl_steps: 5\n", []),
        ("agent:\n  total_steps: x\n", []),
        ("agent:\n  total_steps: -1\n", []),
        ("agent: [\n", []),
        ("", ["agent.nope=1"]),
    ],
)
@pytest.mark.parametrize("command", ["run", "config"])
def test_cli_errors_exit_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, args: list[str], command: str
) -> None:
    path = write(tmp_path, text)
    assert main([command, str(path), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("fastslow: error: ") and "\n" not in err
    assert "Traceback" not in err and str(path) in err


def test_cli_missing_file_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "does/not/exist.yaml"]) == 2
    assert "recipe file not found" in capsys.readouterr().err


def test_cli_config_prints_resolved_yaml(capsys: pytest.CaptureFixture[str], root: str) -> None:
    assert main(["config", f"{root}/recipes/quickstart.yaml", "run.seed=7"]) == 0
    data = yaml.safe_load(capsys.readouterr().out)
    assert data["run"]["seed"] == 7
    assert set(data) == {
        "env",
        "agent",
        "model",
        "planner",
        "sac",
        "switching",
        "logging",
        "run",
        "checkpoint",
    }
    assert data["model"]["hidden_size"] == 200  # defaults are filled in


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--help"], "fastslow run recipes/quickstart.yaml"),
        (["run", "--help"], "metrics.jsonl"),
        (["config", "--help"], "resolved"),
        (["reference", "--help"], "Markdown"),
    ],
)
def test_help_is_useful(capsys: pytest.CaptureFixture[str], argv: list[str], needle: str) -> None:
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 0
    out = capsys.readouterr().out
    assert "usage: fastslow" in out and needle in out


def test_no_command_prints_help_and_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 2
    assert "COMMAND" in capsys.readouterr().out


def test_overrides_are_validated_together(tmp_path: Path) -> None:
    path = write(tmp_path, "")
    cfg = load_config(path, ["model.ensemble_size=3", "model.num_elites=2"])
    assert (cfg.model.ensemble_size, cfg.model.num_elites) == (3, 2)
    with pytest.raises(
        ConfigError,
        match=r"with overrides model\.ensemble_size=3\): "
        r"model\.num_elites: must be <=",
    ):
        load_config(path, ["model.ensemble_size=3"])
    with pytest.raises(
        ConfigError,
        match=r"override 'env\.shifts\.0\.gravity=-1'\): "
        r"env\.shifts\[0\]\.gravity",
    ):
        load_config(
            write(tmp_path, "env:\n  shifts:\n    - {at_step: 5, gravity: 3}\n"),
            ["run.seed=1", "env.shifts.0.gravity=-1"],
        )


def test_planner_agent_needs_the_zero_prior(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"planner\.prior: the planner-only agent"):
        load_config(write(tmp_path, "agent: {kind: planner}\n"))


def test_overrides_are_validated_merged_with_the_file(tmp_path: Path) -> None:
    """An override may repair what the file alone gets wrong; a file's own mistake is its."""
    planner = write(tmp_path, "agent: {kind: planner}\n")
    assert load_config(planner, ["planner.prior=zero"]).planner.prior == "zero"
    bad = write(tmp_path, "model:\n  num_elites: 9\n")
    with pytest.raises(ConfigError) as err:
        load_config(bad, ["run.seed=1"])
    assert str(err.value).startswith(f"{bad}: model.num_elites: must be <=")
