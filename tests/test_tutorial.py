"""The tutorial's code runs as written and switches as it says."""

import contextlib
import io
import re
from pathlib import Path

from fastslow.agents import FastSlowAgent

ROOT = Path(__file__).resolve().parent.parent


def test_tutorial_code_runs_and_switches() -> None:
    text = (ROOT / "docs" / "tutorial.md").read_text()
    (code,) = re.findall(r"```python\n(.*?)```", text, re.S)
    scope: dict = {}
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "docs/tutorial.md", "exec"), scope)
    assert scope["modes"] == ["random", "fast", "fast", "slow", "slow", "fast", "fast"]
    assert isinstance(scope["agent"], FastSlowAgent)  # the library's agent, not a copy
    assert str(scope["modes"]) in out.getvalue()
    assert str(scope["modes"]) in text  # the page shows what the code prints


def test_quickstart_python_code_runs_as_written(tmp_path, monkeypatch) -> None:
    """The quickstart page's "From Python" block, run from the repository root."""
    text = (ROOT / "docs" / "quickstart.md").read_text()
    section = text.split("## From Python", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    monkeypatch.chdir(ROOT)
    # the runs go to a temporary root instead of the repository's runs/
    code = code.replace(
        '"env.shifts.0.at_step=500"]', f'"env.shifts.0.at_step=500", "logging.root_dir={tmp_path}"]'
    )
    assert str(tmp_path) in code, "the quickstart's Python block changed: update this test"
    scope: dict = {}
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "docs/quickstart.md", "exec"), scope)
    returns = eval(out.getvalue().strip().splitlines()[-1])  # the printed list
    assert len(returns) >= 1 and all(isinstance(r, float) for r in returns)
    assert scope["result"].run_dir.path.parent == tmp_path


def test_quickstart_error_message_is_the_real_one(capsys, monkeypatch) -> None:
    """The bad-override example on the quickstart page shows what the CLI prints."""
    from fastslow.cli import main

    text = (ROOT / "docs" / "quickstart.md").read_text()
    block = re.search(r"```text\n\$ fastslow run (.*?)\n(fastslow: error: .*?)\n```", text, re.S)
    assert block, "docs/quickstart.md lost its error-message example"
    args, shown = block.group(1).split(), block.group(2)
    monkeypatch.chdir(ROOT)
    assert main(["run", *args]) == 2
    assert capsys.readouterr().err.strip() == shown
