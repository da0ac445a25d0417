"""One interface for stepping many environments together, and the one factory that gives it.

A :class:`BatchStepper` follows gymnasium's ``VectorEnv`` where it can (``step`` on a batch of
actions, the infos a dict of per-environment arrays) but never autoresets: it steps only the
environments marked ``active``, and an episode restarts only by ``reset_one``, so two episodes
are never mixed. Its numbers are ``env.step``'s: the same observations, rewards, terminations,
truncations and info values (``tests/envs/test_locomotion.py``, ``tests/envs/test_adroit.py``).

:func:`batched` picks the stepper for the environments' kind: ``LocomotionBatch``
(``poil.envs.locomotion``: HalfCheetah, Hopper and Walker2d v5) or ``AdroitBatch``
(``poil.envs.adroit``: door, hammer, pen and relocate); None for anything else, which the
caller steps through ``env.step``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from poil.envs import adroit, locomotion


class BatchStepper(Protocol):
    """Environments stepped together, with the numbers ``env.step`` gives."""

    envs: list[gym.Env]

    def reset(self, seeds: Sequence[int]) -> np.ndarray:
        """``env.reset(seed=s)`` of every environment with its seed; their observations."""
        ...

    def reset_one(self, j: int, seed: int) -> tuple[np.ndarray, dict[str, Any]]:
        """``env.reset(seed=seed)`` of environment ``j``: its observation and info."""
        ...

    def step(
        self, actions: np.ndarray, active: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """Step the environments where ``active`` with their rows of ``actions`` (a row per
        environment): (observations, rewards, terminated, truncated, infos) of those, a row
        each in the order of ``np.flatnonzero(active)``; ``infos`` maps each of ``env.step``'s
        info keys to its rows."""
        ...

    def close(self) -> None:
        """Release what the stepper holds (its threads); the environments are the caller's."""
        ...


STEPPERS: tuple[tuple[Callable[[gym.Env], str | None], Callable[..., BatchStepper]], ...] = (
    (locomotion.batch_kind, locomotion.LocomotionBatch),
    (adroit.batch_kind, adroit.AdroitBatch),
)
"""Each stepper with its ``batch_kind``: the kind of an environment it can step, else None."""


def batched(envs: Sequence[gym.Env], threads: int | None = None) -> BatchStepper | None:
    """The stepper of ``envs`` (all of one kind), its physics on ``threads`` (default: the cores
    this process may use); None when they cannot be stepped as a batch (another environment, an
    extra wrapper, kinds mixed, none at all)."""
    for kind_of, stepper in STEPPERS:
        kinds = {kind_of(env) for env in envs}
        if len(kinds) == 1 and None not in kinds:
            return stepper(envs, threads=threads)
    return None
