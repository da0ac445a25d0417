"""Many gymnasium MuJoCo locomotion environments stepped together, on every core.

``env.step`` of HalfCheetah-v5 costs ~117 us here, of which ~50 us is Python around the physics
(wrappers, info dicts, per-env NumPy). This steps each environment's *own* ``MjData`` with the
calls gymnasium makes (``poil.envs.mjdata``) on a thread pool, then computes observations,
rewards, terminations and the step infos (``x_position``, ``z_distance_from_origin``,
``x_velocity``, ``reward_forward``, ``reward_ctrl``, ``reward_survive``) for all environments at
once with the v5 formulas and the environment's own weights and ranges. Resets still go through
``env.reset``, so start states are gymnasium's. ``tests/envs/test_locomotion.py`` checks
observations, rewards, terminations, truncations and infos against ``env.step`` for every
supported environment.

Supported: HalfCheetah-v5, Hopper-v5, Walker2d-v5, wrapped only by gymnasium's own TimeLimit,
OrderEnforcing and PassiveEnvChecker. Anything else (the v4 environments, extra wrappers) is not
batchable: :func:`poil.envs.batch.batched` gives None and the caller steps it through
``env.step``.
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import numpy as np

from poil.envs.mjdata import MjDataBatch
from poil.envs.tasks import wrapper_chain

KINDS = {
    "gymnasium.envs.mujoco.half_cheetah_v5": "halfcheetah",
    "gymnasium.envs.mujoco.hopper_v5": "hopper",
    "gymnasium.envs.mujoco.walker2d_v5": "walker2d",
}
WRAPPERS = ("TimeLimit", "OrderEnforcing", "PassiveEnvChecker")


def batch_kind(env: gym.Env) -> str | None:
    """The locomotion kind of ``env`` if :class:`LocomotionBatch` can step it, else None."""
    wrappers, base = wrapper_chain(env)
    if any(type(w).__name__ not in WRAPPERS for w in wrappers):
        return None
    return KINDS.get(type(base).__module__)


class LocomotionBatch(MjDataBatch):
    """Steps ``envs`` (all of one supported kind) as a batch; see the module docstring."""

    def __init__(self, envs: Sequence[gym.Env], threads: int | None = None) -> None:
        """``threads``: for the physics (default: the cores this process may use)."""
        kinds = {batch_kind(env) for env in envs}
        if len(kinds) != 1 or None in kinds:
            raise ValueError(
                f"LocomotionBatch needs environments of one supported kind, got {kinds}"
            )
        super().__init__(envs, kinds.pop(), threads)
        base = self.bases[0]
        self.dt = float(base.dt)
        n = len(self.envs)
        self.qpos = np.zeros((n, base.model.nq))
        self.qvel = np.zeros((n, base.model.nv))
        self.init_z = np.array([b.init_qpos[1] for b in self.bases])

    def _gather(self, j: int) -> None:
        data = self.bases[j].data
        self.qpos[j], self.qvel[j] = data.qpos, data.qvel

    def step(
        self, actions: np.ndarray, active: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """Step the environments where ``active``: (observations, rewards, terminated,
        truncated, infos) of those, in the order of ``np.flatnonzero(active)``; ``infos`` holds
        a row per environment of each of ``env.step``'s info keys."""
        idx = np.flatnonzero(active)
        actions = np.asarray(actions)[idx]
        x_before = self.qpos[idx, 0].copy()
        self._advance(idx, actions)
        base = self.bases[0]
        x_after = self.qpos[idx, 0]
        x_velocity = (x_after - x_before) / self.dt
        # The same operations, in the same order and dtypes, as gymnasium's step and _get_rew.
        forward = base._forward_reward_weight * x_velocity
        ctrl_cost = base._ctrl_cost_weight * np.sum(np.square(actions), axis=1)
        infos = {"x_position": x_after}
        if self.kind == "halfcheetah":
            reward = forward - ctrl_cost
            terminated = np.zeros(len(idx), bool)
            infos.update(x_velocity=x_velocity, reward_forward=forward, reward_ctrl=-ctrl_cost)
        else:
            healthy = self._healthy(idx)
            survive = healthy * base._healthy_reward
            reward = forward + survive - ctrl_cost
            terminated = ~healthy & bool(base._terminate_when_unhealthy)
            infos.update(
                z_distance_from_origin=self.qpos[idx, 1] - self.init_z[idx],
                x_velocity=x_velocity,
                reward_forward=forward,
                reward_ctrl=-ctrl_cost,
                reward_survive=survive,
            )
        return self._observations(idx), reward, terminated, self._truncated(idx), infos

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
