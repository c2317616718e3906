"""The slow system: CEM / iCEM on tensors, the model return, priors, the planner policy."""

from fastslow.planners.cem import CEMOptimizer, PlanResult, colored_noise
from fastslow.planners.objective import ModelReturn
from fastslow.planners.policy import PlannerPolicy
from fastslow.planners.priors import ActionFn, PolicyPrior, ZeroPrior

__all__ = [
    "ActionFn",
    "CEMOptimizer",
    "ModelReturn",
    "PlanResult",
    "PlannerPolicy",
    "PolicyPrior",
    "ZeroPrior",
    "colored_noise",
]
