"""The import rule of docs/architecture.md: arrows point down only.

components (envs, models, planners, sac, switching and the small shared modules) import
only components, and ``sac`` and ``planners`` never import each other; ``agents``
import components and agents; the app layer (config, experiments, cli, bench)
may import anything. The rule is read from every ``import`` statement in ``fastslow/``
(doctest examples in docstrings are not imports).
"""

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parent.parent / "fastslow"

COMPONENTS = {
    "envs", "models", "planners", "sac", "switching", "types",
    "keys", "validation", "seeding", "state", "timing", "perf", "devices",
}  # fmt: skip
AGENTS = {"agents"}
APP = {"config", "experiments", "cli", "bench", "__main__", "__init__"}
#: pairs of components that must not import each other (they share types via models)
APART = {("sac", "planners"), ("planners", "sac")}


def _package(path: Path) -> str:
    rel = path.relative_to(PKG)
    return rel.parts[0].removesuffix(".py")


def _imports(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(), filename=str(path))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append((node.lineno, node.module))
    return [(line, m.split(".")[1]) for line, m in found if m.startswith("fastslow.")]


def _allowed(src: str, dst: str) -> bool:
    if src in APP:
        return True
    if (src, dst) in APART:
        return False
    if src in AGENTS:
        return dst in COMPONENTS | AGENTS
    return dst in COMPONENTS


def test_every_module_is_in_a_layer() -> None:
    packages = {_package(p) for p in PKG.rglob("*.py")}
    assert packages <= COMPONENTS | AGENTS | APP, packages - (COMPONENTS | AGENTS | APP)


def test_imports_point_down_only() -> None:
    bad = [
        f"{p.relative_to(PKG.parent)}:{line} imports fastslow.{dst}"
        for p in sorted(PKG.rglob("*.py"))
        for line, dst in _imports(p)
        if not _allowed(_package(p), dst)
    ]
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize(
    ("src", "dst", "ok"),
    [("agents", "experiments", False), ("sac", "planners", False), ("envs", "config", False),
     ("agents", "sac", True), ("experiments", "agents", True)],
)  # fmt: skip
def test_the_rule_itself(src: str, dst: str, ok: bool) -> None:
    assert _allowed(src, dst) is ok
