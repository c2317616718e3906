"""Plain data to a validated :class:`Config` and back, and dotted overrides."""

from __future__ import annotations

import dataclasses
import difflib
import math
import types
import typing
from collections.abc import Mapping, Sequence
from typing import Any, Literal

import yaml

from fastslow.config.fields import ConfigError
from fastslow.config.recipe import Config

# ------------------------------------------------------------------------- conversion
_TYPE_WORDS = {bool: "a boolean", int: "an integer", float: "a number", str: "a string"}


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if tp in _TYPE_WORDS:
        return _TYPE_WORDS[tp]
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(tp))
    if origin in (typing.Union, types.UnionType):
        return " or ".join(
            "null" if a is type(None) else _type_name(a) for a in typing.get_args(tp)
        )
    if origin is list:
        return f"a list of {_type_name(typing.get_args(tp)[0])}"
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return f"a mapping ({tp.__name__})"
    return str(tp)


def _got(value: Any) -> str:
    text = repr(value)
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{text} ({type(value).__name__})"


class _Fail(Exception):
    def __init__(self, path: str, message: str):
        super().__init__(message)
        self.path = path
        self.message = message


def _number_from_str(value: str) -> float | None:
    # PyYAML reads YAML 1.1, where `1e-3` and `1e5` are strings: accept them as numbers.
    try:
        number = float(value.replace("_", ""))
    except ValueError:
        return None
    return number


def _convert(value: Any, tp: Any, path: str) -> Any:
    origin = typing.get_origin(tp)
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return _build(tp, value, path)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(value, arg, path)
            except _Fail:
                pass
        raise _Fail(path, f"expected {_type_name(tp)}, got {_got(value)}")
    if origin is Literal:
        allowed = typing.get_args(tp)
        if value not in allowed:
            hint = ""
            if isinstance(value, str):
                close = difflib.get_close_matches(value, [str(a) for a in allowed], n=1)
                hint = f"; did you mean {close[0]!r}?" if close else ""
            raise _Fail(path, f"expected {_type_name(tp)}, got {_got(value)}{hint}")
        return value
    if origin is list:
        if not isinstance(value, list):
            raise _Fail(path, f"expected {_type_name(tp)}, got {_got(value)}")
        (item_tp,) = typing.get_args(tp)
        return [_convert(v, item_tp, f"{path}[{i}]") for i, v in enumerate(value)]
    if tp is bool:
        if not isinstance(value, bool):
            raise _Fail(path, f"expected a boolean (true/false), got {_got(value)}")
        return value
    if tp is int:
        if isinstance(value, bool):
            raise _Fail(path, f"expected an integer, got {_got(value)}")
        number = _number_from_str(value) if isinstance(value, str) else value
        if isinstance(number, float) and number.is_integer() and abs(number) < 2**62:
            return int(number)
        if isinstance(number, int):
            return number
        raise _Fail(path, f"expected an integer, got {_got(value)}")
    if tp is float:
        if isinstance(value, bool):
            raise _Fail(path, f"expected a number, got {_got(value)}")
        number = _number_from_str(value) if isinstance(value, str) else value
        if isinstance(number, (int, float)) and math.isfinite(number):
            return float(number)
        raise _Fail(path, f"expected a finite number, got {_got(value)}")
    if tp is str:
        if not isinstance(value, str):
            raise _Fail(path, f"expected a string, got {_got(value)}")
        return value
    raise TypeError(f"unsupported config type {tp!r} at {path}")  # a bug in a dataclass


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _all_keys(cls: type, prefix: str = "") -> list[str]:
    out = []
    for f in dataclasses.fields(cls):
        tp = typing.get_type_hints(cls)[f.name]
        key = _join(prefix, f.name)
        out.append(key)
        if isinstance(tp, type) and dataclasses.is_dataclass(tp):
            out.extend(_all_keys(tp, key))
    return out


def _build(cls: type, raw: Any, path: str) -> Any:
    if raw is None:
        raw = {}
    if not isinstance(raw, Mapping):
        raise _Fail(path or "<top>", f"expected {_type_name(cls)}, got {_got(raw)}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in raw.items():
        shown = key if isinstance(key, str) and key.isprintable() and key else repr(key)
        key_path = _join(path, shown)
        if key not in fields:
            names = list(fields)
            close = difflib.get_close_matches(shown, names, n=1, cutoff=0.5)
            if not close:  # a key in the wrong section: look through the whole tree
                root = _all_keys(Config)
                close = difflib.get_close_matches(key_path, root, n=1, cutoff=0.6)
                hint = f"; did you mean {close[0]!r}?" if close else ""
            else:
                hint = f"; did you mean {_join(path, close[0])!r}?"
            section = f"'{path}'" if path else "the recipe"
            raise _Fail(key_path, f"unknown key in {section}{hint} (valid: {', '.join(names)})")
        kwargs[key] = _convert(value, hints[key], key_path)
    obj = cls(**kwargs)
    for f in dataclasses.fields(cls):
        value = getattr(obj, f.name)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            _check_bounds(value, f.metadata, _join(path, f.name))
    if hasattr(obj, "_check"):
        for key, message in obj._check():
            raise _Fail(_join(path, key) if key else path, message)
    return obj


def _check_bounds(value: float, meta: Mapping[str, Any], path: str) -> None:
    if meta.get("ge") is not None and value < meta["ge"]:
        raise _Fail(path, f"must be >= {meta['ge']}, got {value}")
    if meta.get("gt") is not None and value <= meta["gt"]:
        raise _Fail(path, f"must be > {meta['gt']}, got {value}")
    if meta.get("le") is not None and value > meta["le"]:
        raise _Fail(path, f"must be <= {meta['le']}, got {value}")


def from_dict(raw: object, source: str = "<dict>") -> Config:
    """Build and validate a :class:`Config` from plain data (a parsed recipe).

    Args:
        raw: A mapping of sections, as ``yaml.safe_load`` returns it; ``None`` is empty.
            Anything else is a :class:`ConfigError` naming what it got.
        source: What to name in error messages (a file, or a file with overrides).

    Returns:
        The validated config.

    Raises:
        ConfigError: On an unknown key, a wrong type or an impossible value.
    """
    try:
        return _build(Config, raw, "")
    except _Fail as fail:
        raise ConfigError(f"{source}: {fail.path}: {fail.message}") from None


def to_dict(cfg: Config) -> dict[str, Any]:
    """The config as plain data, ready for YAML, JSON or W&B."""
    return dataclasses.asdict(cfg)


def to_yaml(cfg: Config) -> str:
    """The resolved config as a YAML recipe that :func:`load_config` reads back."""
    return yaml.safe_dump(to_dict(cfg), sort_keys=False)


# -------------------------------------------------------------------------- overrides
def _parse_override(text: str) -> tuple[list[str], Any]:
    if "=" not in text:
        raise ConfigError(f"override {text!r}: expected KEY=VALUE, e.g. agent.total_steps=500")
    key, _, value_text = text.partition("=")
    parts = key.strip().split(".")
    if not key.strip() or any(not p for p in parts):
        raise ConfigError(f"override {text!r}: malformed key {key!r}")
    try:
        value = yaml.safe_load(value_text) if value_text.strip() else None
    except yaml.YAMLError as exc:
        raise ConfigError(
            f"override {text!r}: value is not valid YAML: {str(exc).splitlines()[0]}"
        ) from None
    return parts, value


def apply_overrides(raw: Mapping[str, Any] | None, overrides: Sequence[str]) -> dict[str, Any]:
    """Apply ``key.sub=value`` overrides to a parsed recipe (a copy; the input is kept).

    Values are read as YAML (``true``, ``3``, ``1e-3``, ``[1, 2]``, ``null``). A numeric
    part indexes a list: ``env.shifts.0.gravity=5.0``.

    Args:
        raw: The parsed recipe (a mapping, or ``None`` for an empty one).
        overrides: Strings of the form ``a.b.c=value``.

    Returns:
        A new nested dict with the overrides applied.

    Raises:
        ConfigError: On a malformed override or one that walks through a non-mapping.
    """
    import copy

    data = copy.deepcopy(dict(raw or {}))
    for text in overrides:
        parts, value = _parse_override(text)
        node: Any = data
        for i, part in enumerate(parts):
            last = i == len(parts) - 1
            if isinstance(node, list):
                if not part.isdigit() or int(part) >= len(node):
                    raise ConfigError(
                        f"override {text!r}: {'.'.join(parts[: i + 1])!r}: "
                        f"expected a list index below {len(node)}"
                    )
                if last:
                    node[int(part)] = value
                else:
                    node = node[int(part)]
            elif isinstance(node, dict):
                if last:
                    node[part] = value
                else:
                    if node.get(part) is None:
                        node[part] = {}
                    node = node[part]
            else:
                raise ConfigError(
                    f"override {text!r}: {'.'.join(parts[:i])!r} is {_got(node)}, not a mapping"
                )
    return data
