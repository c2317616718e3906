"""The project's own files: lint, docs build, docs in step with the code, README commands."""

import importlib.util
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from fastslow.config import reference_markdown

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent


def tool(name: str) -> str:
    path = BIN / name
    if path.exists():
        return str(path)
    found = shutil.which(name)
    if found is None:
        pytest.fail(f"{name} is not installed: install the test extra (pip install -e '.[test]')")
    return found


def test_ruff_is_clean() -> None:
    out = subprocess.run(
        [tool("ruff"), "check", "--no-cache", str(ROOT)], capture_output=True, text=True
    )
    assert out.returncode == 0, out.stdout + out.stderr


def test_type_checker_is_clean() -> None:
    if importlib.util.find_spec("mypy") is None:
        pytest.fail("mypy is not installed: install the test extra (pip install -e '.[test]')")
    # A bare `mypy` in the root reads [tool.mypy] in pyproject.toml: fastslow/, zero errors.
    out = subprocess.run([sys.executable, "-m", "mypy"], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


def test_docs_build_strict(tmp_path: Path) -> None:
    out = subprocess.run(
        [tool("mkdocs"), "build", "--strict", "-q", "-d", str(tmp_path)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env={"NO_MKDOCS_2_WARNING": "1", "PATH": str(BIN)},
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert (tmp_path / "api" / "index.html").exists()


def test_recipe_reference_in_docs_matches_the_dataclasses() -> None:
    text = (ROOT / "docs" / "recipes.md").read_text()
    match = re.search(r"<!-- reference:start[^>]*-->\n(.*)<!-- reference:end -->", text, re.S)
    assert match, "docs/recipes.md lost its reference markers"
    assert match.group(1) == reference_markdown(), (
        "docs/recipes.md is out of step with fastslow/config.py: run "
        "`fastslow reference --update docs/recipes.md`"
    )


def test_readme_quickstart_has_two_commands_and_ci_runs_the_second() -> None:
    readme = (ROOT / "README.md").read_text()
    section = readme.split("## Quickstart", 1)[1].split("\n## ", 1)[0]
    block = re.search(r"```bash\n(.*?)```", section, re.S).group(1)
    commands = [line for line in block.splitlines() if line and not line.startswith("#")]
    assert len(commands) == 2
    assert "fastslow run recipes/quickstart.yaml" in commands[0]
    assert "pytest" in commands[1]
    ci = (ROOT / ".ci" / "run").read_text()
    assert commands[1] in ci
    assert (ROOT / "recipes" / "quickstart.yaml").exists()
