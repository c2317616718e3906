"""Recipe files: strict YAML reading and :func:`load_config` (a file and its overrides)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from fastslow.config.fields import ConfigError
from fastslow.config.parse import _build, _Fail, _got, _join, apply_overrides, from_dict
from fastslow.config.recipe import Config


class _UniqueKeyLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a key given twice in one mapping.

    PyYAML keeps the last of two equal keys silently, so a recipe with two ``agent:``
    sections runs with half of what it says. Keys brought in by a ``<<`` merge may be
    overridden, as YAML allows.
    """

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: dict[Any, Any] = {}
        lo, hi = node.start_mark.index, node.end_mark.index
        for key_node, _ in node.value:
            mark = key_node.start_mark
            if key_node.tag == "tag:yaml.org,2002:merge" or not lo <= mark.index <= hi:
                continue  # a merge, or a key a merge brought in from elsewhere
            key = self.construct_object(key_node, deep=True)
            try:
                first = seen.setdefault(key, mark)
            except TypeError:  # an unhashable key: the base class reports it
                continue
            if first is not mark:
                raise yaml.constructor.ConstructorError(
                    None,
                    None,
                    f"duplicate key {key!r} (first given at line {first.line + 1})",
                    mark,
                )
        return super().construct_mapping(node, deep=deep)


def read_recipe(path: str | Path) -> dict[str, Any]:
    """Read a recipe file into plain data, with one-line errors for missing or bad files.

    Args:
        path: The recipe's path.

    Returns:
        The parsed mapping (empty for an empty file).

    Raises:
        ConfigError: If the file is missing, unreadable, not YAML or not a mapping.
    """
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"{path}: recipe file not found")
    if path.is_dir():
        raise ConfigError(f"{path}: is a directory, expected a recipe YAML file")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read recipe: {exc}") from None
    try:
        raw = yaml.load(text, Loader=_UniqueKeyLoader)  # a SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f":{mark.line + 1}:{mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{path}{where}: malformed YAML: {problem}") from None
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: expected a mapping of sections at the top, got {_got(raw)}")
    return raw


def load_config(path: str | Path, overrides: Sequence[str] = ()) -> Config:
    """Load a recipe, apply dotted overrides and validate.

    The overrides are applied together to the file, and the result is validated (so
    ``model.ensemble_size=3 model.num_elites=2`` is fine in either order, and an
    override may repair what the file alone gets wrong). An error is blamed on the
    override that set the offending key, on the file where the file alone fails at the
    same key, or on the overrides as a whole for a cross-key check.

    Args:
        path: The recipe YAML file.
        overrides: ``key.sub=value`` strings applied in order.

    Returns:
        The resolved, validated config.

    Raises:
        ConfigError: With a one-line message naming the file, the override and the key.
    """
    raw = read_recipe(path)
    if not overrides:
        return from_dict(raw, source=str(path))
    for text in overrides:  # malformed overrides first, each by name
        try:
            apply_overrides(raw, [text])
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from None
    try:
        applied = apply_overrides(raw, overrides)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    try:
        return _build(Config, applied, "")
    except _Fail as fail:
        blame = [
            t
            for t in overrides
            if _override_path(t) == fail.path
            or fail.path.startswith(_override_path(t) + ".")
            or fail.path.startswith(_override_path(t) + "[")
            or _override_path(t).startswith(fail.path + ".")
        ]
        if blame:
            source = f"{path} (override {blame[-1]!r})"
        elif _fails_at(raw) == fail.path:  # the file's own mistake
            source = str(path)
        else:
            source = f"{path} (with overrides {' '.join(overrides)})"
        raise ConfigError(f"{source}: {fail.path}: {fail.message}") from None


def _fails_at(raw: Any) -> str | None:
    """The key at which ``raw`` alone fails validation, or None if it is valid."""
    try:
        _build(Config, raw, "")
    except _Fail as fail:
        return fail.path
    return None


def _override_path(text: str) -> str:
    """``env.shifts.0.gravity=5`` -> ``env.shifts[0].gravity`` (the error-path spelling)."""
    out = ""
    for part in text.partition("=")[0].strip().split("."):
        out = f"{out}[{part}]" if part.isdigit() else _join(out, part)
    return out
