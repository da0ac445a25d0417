"""``ExpertConfig``: everything that determines an online RL expert run's numbers. Apart from
``poil.expert.train`` so that the command line describes it without importing JAX."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from poil.validation import ConfigError, require_float, require_int, require_widths


@dataclass(frozen=True)
class ExpertConfig:
    """An online RL run: TD3 or SAC on one task, one seed."""

    task: str = "hopper"
    """Task name or gymnasium id (a task's own id is that task unless --raw-env)."""
    algo: Literal["td3", "sac"] = "td3"
    """td3: cheaper updates, the faster route on a CPU; sac: the stochastic-actor alternative."""
    steps: int = 1_000_000
    """Environment steps (one update per step after --start-steps random ones)."""
    seed: int = 0
    """Seed of the network initialisation, exploration and episode resets."""
    hidden: tuple[int, ...] = (256, 256)
    """Actor and critic hidden widths."""
    batch_size: int = 100
    """Replay batch per update (TD3 paper, Fujimoto et al. 2018: 100)."""
    buffer_size: int = 1_000_000
    """Replay buffer capacity (a multiple of --update-every)."""
    start_steps: int = 5_000
    """Uniform random actions before this step; updates start after it."""
    update_every: int = 50
    """Environment steps between blocks of as many updates (one jitted call each)."""
    gamma: float = 0.99
    """Discount."""
    tau: float = 0.005
    """Polyak rate of the target networks."""
    lr: float = 1e-3
    """Adam learning rate of the actor and the critics (TD3 paper: 1e-3; docs/experts.md)."""
    eval_every: int = 10_000
    """Deterministic evaluation every this many steps."""
    eval_episodes: int = 10
    """Episodes per evaluation."""
    eval_seed: int = 10_000
    """Evaluation episode e resets with seed eval_seed + e."""
    checkpoint_every: int = 50_000
    """Steps between checkpoints (and at the last step)."""

    def validate(self) -> ExpertConfig:
        """Every field in its range (``ConfigError`` naming the first that is not)."""
        for name in (
            "steps",
            "batch_size",
            "buffer_size",
            "update_every",
            "eval_every",
            "eval_episodes",
            "checkpoint_every",
        ):
            require_int(name, getattr(self, name), 1)
        for name in ("seed", "start_steps", "eval_seed"):
            require_int(name, getattr(self, name), 0)
        require_widths("hidden", self.hidden)
        require_float("lr", self.lr, 0.0, low_open=True)
        require_float("gamma", self.gamma, 0.0, 1.0, high_open=True)
        require_float("tau", self.tau, 0.0, 1.0, low_open=True)
        if self.buffer_size % self.update_every:
            raise ConfigError(
                f"--buffer-size {self.buffer_size}: expected a multiple of --update-every "
                f"({self.update_every})"
            )
        return self
