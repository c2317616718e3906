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
