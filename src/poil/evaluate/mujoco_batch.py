"""Many gymnasium MuJoCo locomotion environments stepped together, on every core.

``env.step`` of HalfCheetah-v5 costs ~117 us here, of which ~50 us is Python around the physics
(wrappers, info dicts, per-env NumPy). This steps each environment's *own* ``MjData`` with the
same calls gymnasium makes (``data.ctrl[:] = a``, ``mj_step(model, data, nstep=frame_skip)``,
``mj_rnePostConstraint``) on a thread pool (MuJoCo releases the GIL inside ``mj_step``), then
computes observations, rewards and terminations for all environments at once with the v5
formulas and the environment's own weights and ranges. Resets still go through ``env.reset``,
so start states are gymnasium's. ``tests/test_mujoco_batch.py`` checks observations, rewards,
terminations and truncations against ``env.step`` for every supported environment.

Supported: HalfCheetah-v5, Hopper-v5, Walker2d-v5, wrapped only by gymnasium's own TimeLimit,
OrderEnforcing and PassiveEnvChecker. Anything else (Adroit, extra wrappers) is not batchable
and the evaluator steps it through ``env.step``.
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import mujoco
import numpy as np

from poil.devices import CorePool
from poil.tasks import time_limit, wrapper_chain

KINDS = {
    "gymnasium.envs.mujoco.half_cheetah_v5": "halfcheetah",
    "gymnasium.envs.mujoco.hopper_v5": "hopper",
    "gymnasium.envs.mujoco.walker2d_v5": "walker2d",
}
PASSIVE_WRAPPERS = ("TimeLimit", "OrderEnforcing", "PassiveEnvChecker")


def batch_kind(env: gym.Env) -> str | None:
    """The locomotion kind of ``env`` if it can be stepped by :class:`MujocoBatch`, else None."""
    wrappers, base = wrapper_chain(env)
    if any(type(w).__name__ not in PASSIVE_WRAPPERS for w in wrappers):
        return None
    return KINDS.get(type(base).__module__)


class MujocoBatch:
    """Steps ``envs`` (all of one supported kind) as a batch; see the module docstring."""

    def __init__(self, envs: Sequence[gym.Env], threads: int | None = None) -> None:
        kinds = {batch_kind(env) for env in envs}
        if len(kinds) != 1 or None in kinds:
            raise ValueError(f"MujocoBatch needs environments of one supported kind, got {kinds}")
        self.kind = kinds.pop()
        self.envs = list(envs)
        self.bases = [env.unwrapped for env in envs]
        base = self.bases[0]
        self.frame_skip, self.dt = int(base.frame_skip), float(base.dt)
        self.max_steps = time_limit(envs[0])
        n = len(envs)
        self.qpos = np.zeros((n, base.model.nq))
        self.qvel = np.zeros((n, base.model.nv))
        self.steps = np.zeros(n, np.int64)
        self._pool = CorePool(n, threads)
        self.threads = self._pool.threads

    def reset(self, seeds: Sequence[int]) -> np.ndarray:
        """Reset every environment with its seed (through ``env.reset``); their observations."""
        for j, (env, seed) in enumerate(zip(self.envs, seeds, strict=True)):
            env.reset(seed=int(seed))
            self.qpos[j], self.qvel[j] = self.bases[j].data.qpos, self.bases[j].data.qvel
        self.steps[:] = 0
        return self._observations(np.arange(len(self.envs)))

    def _simulate(self, idx: np.ndarray, actions: np.ndarray) -> None:
        for j, action in zip(idx, actions, strict=True):
            base = self.bases[j]
            model, data = base.model, base.data
            data.ctrl[:] = action
            mujoco.mj_step(model, data, nstep=self.frame_skip)
            mujoco.mj_rnePostConstraint(model, data)
            self.qpos[j], self.qvel[j] = data.qpos, data.qvel

    def step(
        self, actions: np.ndarray, active: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Step the environments where ``active``: (observations, rewards, terminated,
        truncated) of those, in the order of ``np.flatnonzero(active)``."""
        idx = np.flatnonzero(active)
        actions = np.asarray(actions)[idx]
        x_before = self.qpos[idx, 0].copy()
        self._pool.run(lambda p: self._simulate(idx[p], actions[p]), len(idx))
        self.steps[idx] += 1
        base = self.bases[0]
        x_velocity = (self.qpos[idx, 0] - x_before) / self.dt
        # The same operations, in the same order and dtypes, as gymnasium's _get_rew.
        forward = base._forward_reward_weight * x_velocity
        ctrl_cost = base._ctrl_cost_weight * np.sum(np.square(actions), axis=1)
        if self.kind == "halfcheetah":
            reward = forward - ctrl_cost
            terminated = np.zeros(len(idx), bool)
        else:
            healthy = self._healthy(idx)
            reward = forward + healthy * base._healthy_reward - ctrl_cost
            terminated = ~healthy & bool(base._terminate_when_unhealthy)
        if self.max_steps is None:
            truncated = np.zeros(len(idx), bool)
        else:
            truncated = self.steps[idx] >= self.max_steps
        return self._observations(idx), reward, terminated, truncated

    def _healthy(self, idx: np.ndarray) -> np.ndarray:
        base = self.bases[0]
        z, angle = self.qpos[idx, 1], self.qpos[idx, 2]
        (min_z, max_z), (min_a, max_a) = base._healthy_z_range, base._healthy_angle_range
        healthy = (min_z < z) & (z < max_z) & (min_a < angle) & (angle < max_a)
        if self.kind == "hopper":
            state = np.concatenate([self.qpos[idx], self.qvel[idx]], axis=1)[:, 2:]
            low, high = base._healthy_state_range
            healthy &= np.all((low < state) & (state < high), axis=1)
        return healthy

    def _observations(self, idx: np.ndarray) -> np.ndarray:
        base = self.bases[0]
        position = self.qpos[idx]
        velocity = self.qvel[idx]
        if self.kind != "halfcheetah":
            velocity = np.clip(velocity, -10, 10)
        if base._exclude_current_positions_from_observation:
            position = position[:, 1:]
        return np.concatenate([position, velocity], axis=1)

    def close(self) -> None:
        self._pool.close()
