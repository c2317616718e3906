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


#: Public signatures that say ``Any`` on purpose, and why.
ANY_ALLOWED = {
    # a checkpoint part's state is whatever its kind saves (tensor, dict, bytes)
    "fastslow/state.py state_of -> return",
    "fastslow/state.py load_into state",
    # a dotted recipe key's value: int, float, str, list or a sub-config
    "fastslow/experiments/build.py recipe_value -> return",
    # nn.Module.__setattr__ takes any value
    "fastslow/switching/detectors.py DetectorTransform.__setattr__ value",
}
#: ``Any`` in these forms is what the data is (JSON-like metrics, state dicts).
ANY_FORMS = re.compile(r"\b(dict|Mapping)\[str, Any\]")


def _public_any(path: Path, allowed_seen: set[str]) -> list[str]:
    """``Any`` in the public signatures and class attributes of one module.

    Entries of :data:`ANY_ALLOWED` met here go into ``allowed_seen`` instead.
    """
    import ast

    rel = path.relative_to(ROOT).as_posix()
    found: list[str] = []

    def check(where: str, ann: ast.expr | None) -> None:
        if ann is None:  # unannotated: Any by default
            found.append(f"{rel} {where}: not annotated")
            return
        text = ast.unparse(ann)
        if re.search(r"\bAny\b", ANY_FORMS.sub("", text)):
            if f"{rel} {where}" in ANY_ALLOWED:
                allowed_seen.add(f"{rel} {where}")
            else:
                found.append(f"{rel} {where}: {text}")

    def visit(node: ast.AST, prefix: str) -> None:
        for n in ast.iter_child_nodes(node):
            if isinstance(n, ast.ClassDef) and not n.name.startswith("_"):
                visit(n, f"{prefix}{n.name}.")
            elif isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef):
                dunder = n.name.startswith("__") and n.name.endswith("__")
                if n.name.startswith("_") and not dunder:
                    continue
                a = n.args
                args = a.posonlyargs + a.args + a.kwonlyargs
                if isinstance(node, ast.ClassDef) and args and args[0].arg in ("self", "cls"):
                    args = args[1:]
                for arg in args:
                    check(f"{prefix}{n.name} {arg.arg}", arg.annotation)
                for star in (a.vararg, a.kwarg):  # *args / **kwargs: Any is fine, none is not
                    if star is not None and star.annotation is None:
                        check(f"{prefix}{n.name} *{star.arg}", None)
                check(f"{prefix}{n.name} -> return", n.returns)
            elif isinstance(n, ast.AnnAssign) and isinstance(node, ast.ClassDef):
                check(f"{prefix}{ast.unparse(n.target)}", n.annotation)

    visit(ast.parse(path.read_text(encoding="utf-8")), "")
    return found


def test_public_signatures_say_what_they_take() -> None:
    # every public parameter and return is annotated; *args / **kwargs: Any and the forms
    # of ANY_FORMS pass; anything else needs a type (or a line in ANY_ALLOWED saying why
    # it cannot have one). Module-level functions and public classes' methods and
    # attributes are read, nested blocks (if/try at module level) are not: none exist.
    files = sorted((ROOT / "fastslow").rglob("*.py"))
    assert len(files) > 50, files
    seen: set[str] = set()
    found = [f for p in files for f in _public_any(p, seen)]
    assert not found, "public signatures typed Any or not annotated:\n" + "\n".join(found)
    assert seen == ANY_ALLOWED, f"stale ANY_ALLOWED entries: {sorted(ANY_ALLOWED - seen)}"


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
        "docs/recipes.md is out of step with fastslow/config/: run "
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
