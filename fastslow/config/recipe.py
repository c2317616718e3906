"""A whole recipe: :class:`Config`, one field per section, and its cross-section checks."""

from __future__ import annotations

from dataclasses import dataclass

from fastslow.config.detectors import (
    SwitchingConfig,
)
from fastslow.config.env import AgentConfig, EnvConfig
from fastslow.config.fields import _f
from fastslow.config.learning import ModelConfig, PlannerConfig, SACConfig
from fastslow.config.run import CheckpointConfig, LoggingConfig, RunConfig


@dataclass
class Config:
    """A whole recipe: one field per section."""

    env: EnvConfig = _f(factory=EnvConfig, help="The real environment.")
    agent: AgentConfig = _f(factory=AgentConfig, help="Which agent runs, and its budget.")
    model: ModelConfig = _f(factory=ModelConfig, help="The dynamics model.")
    planner: PlannerConfig = _f(factory=PlannerConfig, help="The planner.")
    sac: SACConfig = _f(factory=SACConfig, help="Model-based SAC.")
    switching: SwitchingConfig = _f(factory=SwitchingConfig, help="Fast/slow switching.")
    logging: LoggingConfig = _f(factory=LoggingConfig, help="Run directory and logging.")
    run: RunConfig = _f(factory=RunConfig, help="Seed and device.")
    checkpoint: CheckpointConfig = _f(
        factory=CheckpointConfig, help="Checkpoints, resume and non-finite losses."
    )

    def _check(self) -> list[tuple[str, str]]:
        total = self.agent.total_steps
        burn_in = self.run.init_from is None and self.agent.kind != "random"
        if burn_in and self.agent.random_steps > total:
            return [
                (
                    "agent.random_steps",
                    f"must be <= agent.total_steps ({total}), got {self.agent.random_steps}: "
                    "the run would end inside its random burn-in",
                )
            ]
        late = [(i, s.at_step) for i, s in enumerate(self.env.shifts) if s.at_step >= total]
        if late:
            i, at = late[0]
            return [
                (
                    f"env.shifts[{i}].at_step",
                    f"must be < agent.total_steps ({total}), got {at}: the shift would "
                    "never happen; lengthen the run or drop the shift",
                )
            ]
        if self.agent.kind == "model_error" and self.run.init_from is None:
            return [
                (
                    "run.init_from",
                    "agent.kind: model_error measures a trained model; name the run to "
                    "measure (run.init_from=RUN_DIR)",
                )
            ]
        if self.agent.kind == "planner" and self.planner.prior == "sac":
            return [
                (
                    "planner.prior",
                    "the planner-only agent has no SAC policy to centre on; "
                    "set planner.prior: zero",
                )
            ]
        model_free = self.agent.kind == "sac" and not self.sac.model_based
        if self.switching.watch and (self.agent.kind in ("random", "model_error") or model_free):
            what = "model-free SAC" if model_free else f"agent.kind {self.agent.kind!r}"
            return [
                (
                    "switching.watch",
                    f"{what} fits no dynamics model for detectors to read, or does not "
                    "learn; watch from a model-based agent (sac, planner, fast_slow)",
                )
            ]
        return []
