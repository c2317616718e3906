"""The recipe key reference (``fastslow reference``; ``docs/recipes.md`` holds it)."""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Mapping
from typing import Any, Literal

import yaml

from fastslow.config.parse import _join
from fastslow.config.recipe import Config


def _default_text(f: dataclasses.Field) -> str:
    if f.default is not dataclasses.MISSING:
        value = f.default
    elif f.default_factory is not dataclasses.MISSING:
        value = f.default_factory()
        if dataclasses.is_dataclass(value):
            return "(section)"
    else:
        return "(required)"
    return (
        "`"
        + yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("...").strip()
        + "`"
    )


def _tp_text(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin is Literal:
        return " \\| ".join(f"`{a}`" for a in typing.get_args(tp))
    if origin in (typing.Union, types.UnionType):
        return " \\| ".join("null" if a is type(None) else _tp_text(a) for a in typing.get_args(tp))
    if origin is list:
        return f"list[{_tp_text(typing.get_args(tp)[0])}]"
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return tp.__name__
    return getattr(tp, "__name__", str(tp))


def _bounds_text(meta: Mapping[str, Any]) -> str:
    parts = []
    if meta.get("gt") is not None:
        parts.append(f"> {meta['gt']}")
    if meta.get("ge") is not None:
        parts.append(f">= {meta['ge']}")
    if meta.get("le") is not None:
        parts.append(f"<= {meta['le']}")
    return ", ".join(parts)


def reference_markdown() -> str:
    """Markdown tables of every recipe key: type, default, meaning, paper source.

    ``docs/recipes.md`` holds this text between markers; a test keeps them in step.

    Returns:
        The reference as Markdown.
    """
    lines: list[str] = []

    def section(cls: type, prefix: str) -> None:
        hints = typing.get_type_hints(cls)
        lines.append(f"### `{prefix}`" if prefix else "### top level")
        lines.append("")
        doc = (cls.__doc__ or "").strip().splitlines()[0]
        lines.append(doc)
        lines.append("")
        lines.append("| key | type | default | bounds | meaning | paper |")
        lines.append("| --- | --- | --- | --- | --- | --- |")
        nested: list[tuple[type, str]] = []
        for f in dataclasses.fields(cls):
            tp = hints[f.name]
            key = _join(prefix, f.name)
            row = [
                f"`{key}`",
                _tp_text(tp),
                _default_text(f),
                _bounds_text(f.metadata),
                f.metadata["help"],
                f.metadata.get("paper") or "",
            ]
            lines.append("| " + " | ".join(row) + " |")
            if isinstance(tp, type) and dataclasses.is_dataclass(tp):
                nested.append((tp, key))
            elif typing.get_origin(tp) is list and dataclasses.is_dataclass(typing.get_args(tp)[0]):
                nested.append((typing.get_args(tp)[0], key + "[]"))
        lines.append("")
        for sub, key in nested:
            section(sub, key)

    for f in dataclasses.fields(Config):
        section(typing.get_type_hints(Config)[f.name], f.name)
    return "\n".join(lines).rstrip() + "\n"
