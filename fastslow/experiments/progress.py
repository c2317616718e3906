"""A progress bar for long runs: real steps, latest eval return, acting system."""

from __future__ import annotations

import sys
from typing import Any

from tqdm.auto import tqdm

__all__ = ["Progress"]


class Progress:
    """A tqdm bar over real-env steps with the run's vital signs in its postfix.

    Args:
        total: Real-env steps of the run.
        enabled: Draw the bar (on stderr); when False every call is a no-op.
        initial: Steps already done (a resumed run).

    Examples:
        >>> bar = Progress(1000, enabled=False)
        >>> bar.advance(250, mode="fast", eval_return=12.5)
        >>> bar.n
        250
        >>> bar.close()
    """

    def __init__(self, total: int, *, enabled: bool = True, initial: int = 0) -> None:
        self.n = initial
        self._postfix: dict[str, Any] = {}
        self._bar = (
            tqdm(
                total=total,
                initial=initial,
                unit="step",
                desc="real steps",
                dynamic_ncols=True,
                mininterval=0.5,
                file=sys.stderr,
            )
            if enabled
            else None
        )

    def advance(self, steps: int, **postfix: Any) -> None:
        """Count ``steps`` more real steps and update the shown values."""
        self.n += steps
        self._postfix.update(
            {
                k: (round(v, 1) if isinstance(v, float) else v)
                for k, v in postfix.items()
                if v is not None
            }
        )
        if self._bar is not None:
            self._bar.set_postfix(self._postfix, refresh=False)
            self._bar.update(steps)

    def rewind(self, n: int) -> None:
        """Set the count back to ``n`` steps (a rollback to a checkpoint)."""
        self.n = n
        if self._bar is not None:
            self._bar.n = n
            self._bar.refresh()

    def write(self, message: str) -> None:
        """Print a line above the bar (or to stderr without one)."""
        if self._bar is not None:
            self._bar.write(message, file=sys.stderr)
        else:
            print(message, file=sys.stderr)

    def close(self) -> None:
        """Close the bar."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
