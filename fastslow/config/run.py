"""The ``logging``, ``run`` and ``checkpoint`` sections: where a run writes, how it runs."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from fastslow.config.fields import _f


@dataclass
class WandbConfig:
    """Weights & Biases logging (off unless enabled; offline unless online is asked)."""

    enabled: bool = _f(False, help="Write a W&B run next to the metrics file.")
    mode: Literal["offline", "online"] = _f(
        "offline", help="`offline` never touches the network; `online` only if you say so."
    )
    project: str = _f("fastslow", help="W&B project.")
    entity: str | None = _f(None, help="W&B entity (team or user); None for your default.")
    group: str | None = _f(None, help="W&B group; None groups by recipe name.")
    tags: list[str] = _f(factory=list, help="W&B tags.")


@dataclass
class LoggingConfig:
    """Where and how a run records itself."""

    root_dir: str = _f("runs", help="Directory under which run directories are created.")
    run_name: str | None = _f(
        None, help="Run directory name; None gives <recipe>-s<seed>-<timestamp>."
    )
    progress: bool = _f(True, help="Show a progress bar on stderr.")
    wandb: WandbConfig = _f(factory=WandbConfig, help="Weights & Biases settings.")


@dataclass
class RunConfig:
    """Seed, device and threads."""

    seed: int = _f(0, help="Seeds torch, numpy, random and the envs.", ge=0)
    device: str = _f(
        "cpu",
        help="Torch device of the model, SAC, D_real, D_art and the planners (`cpu`, "
        "`cuda`, `cuda:1`, ...); the envs, their transforms and the collector stay on the "
        "CPU. A device this machine does not have is refused at load time.",
    )
    threads: int | None = _f(None, help="torch.set_num_threads; None keeps torch's default.", ge=1)
    init_from: str | None = _f(
        None,
        help="Start from another run's last good checkpoint (its run directory, or one "
        "checkpoint file), or from a packaged one (pretrained:NAME, or DIR/NAME.pt for "
        "one written with `fastslow package --out DIR`): the model, D_real, SAC (when "
        "both agents have one), the step count and the metrics so far are taken over; "
        "envs, planners and RNGs start fresh from run.seed. The shared pretraining of "
        "the paper's Figs. 6-8.",
        paper="Sec. IV-D: identical model and SAC policy at the change",
    )

    def _check(self) -> list[tuple[str, str]]:
        if not (self.device == "cpu" or self.device.startswith(("cuda", "mps", "xpu"))):
            return [
                (
                    "device",
                    f"expected 'cpu' or a torch device such as 'cuda:0', got {self.device!r}",
                )
            ]
        if self.device == "cpu":
            return []
        import torch

        kind, _, index = self.device.partition(":")
        backend = getattr(torch, kind, None)
        available = bool(backend is not None and backend.is_available())
        if not available:
            return [
                (
                    "device",
                    f"{self.device!r}: no {kind} device on this machine "
                    f"(torch.{kind}.is_available() is False); use run.device=cpu",
                )
            ]
        if index:
            count = int(getattr(backend, "device_count", lambda: 1)())
            if not index.isdigit() or int(index) >= count:
                return [
                    (
                        "device",
                        f"{self.device!r}: this machine has {count} {kind} device(s), "
                        f"{kind}:0 to {kind}:{count - 1}",
                    )
                ]
        return []


@dataclass
class CheckpointConfig:
    """When a run saves its whole state, and what a non-finite loss does."""

    every: int = _f(
        10_000,
        help="Save a checkpoint every this many real steps (at the end of the episode "
        "that crosses the mark) and at the end; 0 saves only at the end.",
        ge=0,
    )
    keep: int = _f(
        2, help="Checkpoints kept; older ones are deleted once a new one is whole.", ge=1
    )
    on_nan: Literal["stop", "rollback"] = _f(
        "stop",
        help="A non-finite model or SAC loss: `stop` the run with a message naming the "
        "component and step, or `rollback` to the last good checkpoint and go on with "
        "re-seeded randomness.",
    )
    max_rollbacks: int = _f(3, help="Rollbacks allowed before the run stops anyway.", ge=0)
