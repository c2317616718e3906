"""fastslow: TorchRL components for agents that think fast and slow.

A model-based SAC policy (fast) and a CEM planner (slow) share one learned dynamics
model; switching logic decides which acts when the world's dynamics change.
"""

__version__ = "0.1.0"
