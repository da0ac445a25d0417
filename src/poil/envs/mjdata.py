"""What the batch steppers share: each environment's *own* ``MjData`` stepped with the calls
gymnasium's ``MujocoEnv.do_simulation`` makes (``data.ctrl[:] = ctrl``, ``mj_step(model, data,
nstep=frame_skip)``, ``mj_rnePostConstraint``), on a thread pool (MuJoCo releases the GIL inside
``mj_step``); resets through ``env.reset``, so start states are the environments' own; the
TimeLimit's truncation counted here, as the wrappers are not stepped."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from poil.devices import CorePool
from poil.envs.tasks import time_limit


class MjDataBatch:
    """``envs`` (all of one ``kind``) stepped through their ``MjData``; a subclass copies what
    its formulas read (:meth:`_gather`) and computes observations, rewards and infos."""

    def __init__(self, envs: Sequence[gym.Env], kind: str, threads: int | None) -> None:
        """``threads``: for the physics (default: the cores this process may use)."""
        self.kind = kind
        self.envs = list(envs)
        self.bases: list[Any] = [env.unwrapped for env in self.envs]
        self.frame_skip = int(self.bases[0].frame_skip)
        self.max_steps = time_limit(self.envs[0])
        self.steps = np.zeros(len(self.envs), np.int64)
        self._pool = CorePool(len(self.envs), threads)
        self.threads = self._pool.threads

    def _gather(self, j: int) -> None:
        """Copy environment ``j``'s state into the batch's arrays."""
        raise NotImplementedError

    def reset_one(self, j: int, seed: int) -> tuple[np.ndarray, dict[str, Any]]:
        """``env.reset(seed=seed)`` of environment ``j``: its observation and info."""
        obs, info = self.envs[j].reset(seed=int(seed))
        self.steps[j] = 0
        self._gather(j)
        return obs, info

    def reset(self, seeds: Sequence[int]) -> np.ndarray:
        """Reset every environment with its seed (through ``env.reset``); their observations."""
        pairs = zip(range(len(self.envs)), seeds, strict=True)
        return np.stack([self.reset_one(j, s)[0] for j, s in pairs])

    def _advance(self, idx: np.ndarray, ctrl: np.ndarray) -> None:
        """Step environments ``idx`` with their rows of ``ctrl``, ``frame_skip`` physics steps."""
        self._pool.run(lambda p: self._simulate(idx[p], ctrl[p]), len(idx))
        self.steps[idx] += 1

    def _simulate(self, idx: np.ndarray, ctrl: np.ndarray) -> None:
        for j, c in zip(idx, ctrl, strict=True):
            b = self.bases[j]
            b.data.ctrl[:] = c
            mujoco.mj_step(b.model, b.data, nstep=self.frame_skip)
            mujoco.mj_rnePostConstraint(b.model, b.data)
            self._gather(j)

    def _truncated(self, idx: np.ndarray) -> np.ndarray:
        """The TimeLimit's truncation of environments ``idx`` after their step."""
        if self.max_steps is None:
            return np.zeros(len(idx), bool)
        return self.steps[idx] >= self.max_steps

    def close(self) -> None:
        """Stop the thread pool (the environments are the caller's)."""
        self._pool.close()
