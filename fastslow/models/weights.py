"""Per-sample weights for model training: count samples after a change higher.

The paper (Sec. III) weights the samples the planner collects after a dynamics change
higher than the old ones when refitting the model, but gives no number. Three schemes:

- ``uniform``: every sample weighs 1;
- ``after_change``: samples collected at or after the last change weigh
  ``new_weight``, older ones 1 (the paper's scheme);
- ``exponential``: weight ``2 ** ((t - t_newest) / half_life)`` by collection step
  ``t``: a sample ``half_life`` steps older than the newest weighs half as much.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
from torch import Tensor

__all__ = ["SampleWeighting", "Weighting", "recency_weights"]

Weighting = Literal["uniform", "after_change", "exponential"]


def recency_weights(
    collected_at: Tensor,
    *,
    scheme: Weighting = "uniform",
    change_step: int | None = None,
    new_weight: float = 1.0,
    half_life: float = 10_000.0,
) -> Tensor:
    """Weights for samples collected at the given global steps.

    Args:
        collected_at: ``[N]`` global real-env step at which each sample was collected.
        scheme: ``uniform``, ``after_change`` or ``exponential``.
        change_step: The last detected change, for ``after_change`` (``None``: no change
            yet, so uniform).
        new_weight: Weight of post-change samples for ``after_change``.
        half_life: Steps over which the weight halves, for ``exponential``.

    Returns:
        ``[N]`` float32 weights.

    Examples:
        >>> t = torch.tensor([0, 100, 200, 300])
        >>> recency_weights(t, scheme="after_change", change_step=200, new_weight=5.0).tolist()
        [1.0, 1.0, 5.0, 5.0]
        >>> recency_weights(t, scheme="exponential", half_life=100).tolist()
        [0.125, 0.25, 0.5, 1.0]
    """
    t = collected_at.flatten().to(torch.float64)
    if scheme == "uniform" or (scheme == "after_change" and change_step is None):
        w = torch.ones_like(t)
    elif scheme == "after_change":
        assert change_step is not None  # the first branch took the None case
        w = torch.where(t >= change_step, torch.full_like(t, new_weight), torch.ones_like(t))
    elif scheme == "exponential":
        w = torch.exp2((t - t.max()) / half_life)
    else:
        raise ValueError(
            f"recency_weights: unknown scheme {scheme!r}; expected 'uniform', "
            "'after_change' or 'exponential'"
        )
    return w.to(torch.float32)


@dataclass
class SampleWeighting:
    """A weighting scheme as a callable: ``weights(collected_at, change_step)``.

    What the agents take for their model fits (the recipe's ``model.weighting``,
    ``model.new_sample_weight`` and ``model.weight_half_life``).

    Attributes:
        scheme: ``uniform``, ``after_change`` or ``exponential``.
        new_weight: Weight of post-change samples for ``after_change``.
        half_life: Steps over which the weight halves, for ``exponential``.

    Examples:
        >>> weigh = SampleWeighting("after_change", new_weight=5.0)
        >>> weigh(torch.tensor([0, 100, 200]), 100).tolist()
        [1.0, 5.0, 5.0]
    """

    scheme: Weighting = "after_change"
    new_weight: float = 5.0
    half_life: float = 10_000.0

    def __call__(self, collected_at: Tensor, change_step: int | None) -> Tensor:
        """``[N]`` weights of samples collected at ``collected_at``."""
        return recency_weights(
            collected_at,
            scheme=self.scheme,
            change_step=change_step,
            new_weight=self.new_weight,
            half_life=self.half_life,
        )
