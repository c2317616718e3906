"""The field helper every recipe section uses, and the error every check raises."""

from __future__ import annotations

import dataclasses
from dataclasses import field
from typing import Any


class ConfigError(ValueError):
    """A recipe or override that cannot become a valid :class:`Config`.

    The message is one line that names the source (file and override), the dotted key
    and what was expected, so that a CLI can print it as it is.
    """


def _f(
    default: Any = dataclasses.MISSING,
    *,
    help: str,
    paper: str | None = None,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    factory: Any = dataclasses.MISSING,
) -> Any:
    """A dataclass field with its documentation and bounds in the metadata."""
    meta = {"help": help, "paper": paper, "ge": ge, "gt": gt, "le": le}
    if factory is not dataclasses.MISSING:
        return field(default_factory=factory, metadata=meta)
    return field(default=default, metadata=meta)
