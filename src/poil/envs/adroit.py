"""Adroit hand environments (door, hammer, pen, relocate) stepped together.

gymnasium-robotics' ``env.step`` spends 12-33% of its time in Python around the physics (the
action's scaling, the observation's and the reward's NumPy on one environment, the wrappers).
This steps each environment's *own* ``MjData`` with the calls gymnasium makes
(``poil.envs.mjdata``, on ``ctrl = act_mean + clip(a, -1, 1) * act_rng``), then computes the
observations, the dense rewards and the ``success`` infos of all of them at once with the
environments' own formulas, in the same operations and dtypes; each norm and dot product is
still one ``ndarray.dot`` per environment, the call ``np.linalg.norm`` makes, so the values are
the same to the last bit. Resets go through ``env.reset``, so start states are
gymnasium-robotics'. With ``threads`` > 1 the environments' physics runs on a thread pool.
``tests/envs/test_adroit.py`` checks observations, rewards, terminations, truncations and infos
against ``env.step`` for every task.

Supported: ``AdroitHand{Door,Hammer,Pen,Relocate}-v1`` with dense rewards, wrapped only by
gymnasium's TimeLimit, OrderEnforcing and PassiveEnvChecker and poil's PenDropTermination.
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import numpy as np

from poil.envs.mjdata import MjDataBatch
from poil.envs.tasks import PEN_DROP_HEIGHT, PenDropTermination, wrapper_chain

_MODULE = "gymnasium_robotics.envs.adroit_hand.adroit_"
KINDS = {f"{_MODULE}{k}": k for k in ("door", "hammer", "pen", "relocate")}
WRAPPERS = ("TimeLimit", "OrderEnforcing", "PassiveEnvChecker", "PenDropTermination")


def batch_kind(env: gym.Env) -> str | None:
    """The Adroit task of ``env`` if :class:`AdroitBatch` can step it, else None."""
    wrappers, base = wrapper_chain(env)
    if any(type(w).__name__ not in WRAPPERS for w in wrappers):
        return None
    kind = KINDS.get(type(base).__module__)
    return kind if kind is not None and not base.sparse_reward else None


def _row_norms(x: np.ndarray) -> np.ndarray:
    """``np.linalg.norm`` of each row (``sqrt(v.dot(v))``, as it computes a vector's)."""
    return np.sqrt(np.array([v.dot(v) for v in x]))


def _row_dots(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.array([a.dot(b) for a, b in zip(x, y, strict=True)])


class AdroitBatch(MjDataBatch):
    """Steps ``envs`` (all of one Adroit task) as a batch; see the module docstring."""

    def __init__(self, envs: Sequence[gym.Env], threads: int | None = None) -> None:
        """``threads``: for the physics (default: the cores this process may use)."""
        kinds = {batch_kind(env) for env in envs}
        if len(kinds) != 1 or None in kinds:
            raise ValueError(f"AdroitBatch needs environments of one Adroit task, got {kinds}")
        super().__init__(envs, kinds.pop(), threads)
        self.pen_drop = any(isinstance(w, PenDropTermination) for w in wrapper_chain(envs[0])[0])
        base = self.bases[0]
        n, model = len(self.envs), base.model
        self.qpos = np.zeros((n, model.nq))
        self.qvel = np.zeros((n, model.nv))
        self.site_xpos = np.zeros((n, model.nsite, 3))
        self.xpos = np.zeros((n, model.nbody, 3))
        self.xquat = np.zeros((n, model.nbody, 4))
        self.sensordata = np.zeros((n, model.nsensordata))
        if self.kind == "hammer":
            self.nail_sensor = base._model_names.sensor_name2id["S_nail"]

    def _gather(self, j: int) -> None:
        data = self.bases[j].data
        self.qpos[j], self.qvel[j] = data.qpos, data.qvel
        self.site_xpos[j], self.xpos[j] = data.site_xpos, data.xpos
        if self.kind == "hammer":
            self.xquat[j], self.sensordata[j] = data.xquat, data.sensordata

    def step(
        self, actions: np.ndarray, active: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """Step the environments where ``active`` with their rows of ``actions``:
        (observations, rewards, terminated, truncated, infos) of those, in the order of
        ``np.flatnonzero(active)``; ``infos``: ``{"success": ...}``, a row per environment, as
        ``env.step``'s info says it."""
        idx = np.flatnonzero(active)
        base = self.bases[0]
        ctrl = base.act_mean + np.clip(np.asarray(actions)[idx], -1.0, 1.0) * base.act_rng
        self._advance(idx, ctrl)
        obs, reward, success = getattr(self, f"_{self.kind}")(idx)
        terminated = np.zeros(len(idx), bool)
        if self.pen_drop:
            terminated = self.xpos[idx, base.obj_body_id, 2] < PEN_DROP_HEIGHT
        return obs, reward, terminated, self._truncated(idx), {"success": success}

    # The four tasks' _get_obs and step, row-wise: the same operations in the same order;
    # each gives (observations, rewards, successes).

    def _door(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        b = self.bases[0]
        qpos, qvel, sites = self.qpos[idx], self.qvel[idx], self.site_xpos[idx]
        handle, palm = sites[:, b.handle_site_id], sites[:, b.grasp_site_id]
        door = qpos[:, b.door_hinge_addrs]
        door_open = np.where(door > 1.0, 1.0, -1.0)
        obs = np.concatenate(
            [
                qpos[:, 1:-2],
                qpos[:, -1:],
                door[:, None],
                palm,
                handle,
                palm - handle,
                door_open[:, None],
            ],
            axis=1,
        )
        reward = 0.1 * _row_norms(palm - handle)
        reward = reward + -0.1 * (door - 1.57) * (door - 1.57)
        reward = reward + -1e-5 * np.sum(qvel**2, axis=1)
        reward = np.where(door > 0.2, reward + 2, reward)
        reward = np.where(door > 1.0, reward + 8, reward)
        reward = np.where(door > 1.35, reward + 10, reward)
        return obs, reward, door >= 1.35

    def _hammer(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        from gymnasium_robotics.utils.rotations import quat2euler  # 0.1 s: Adroit only

        b = self.bases[0]
        qpos, qvel, sites = self.qpos[idx], self.qvel[idx], self.site_xpos[idx]
        hammer = self.xpos[idx, b.obj_body_id]
        rotation = quat2euler(self.xquat[idx, b.obj_body_id])
        palm, target = sites[:, b.S_grasp_site_id], sites[:, b.target_obj_site_id]
        head, goal = sites[:, b.tool_site_id], sites[:, b.goal_site_id]
        nail_impact = np.clip(self.sensordata[idx, self.nail_sensor], -1.0, 1.0)
        obs = np.concatenate(
            [
                qpos[:, :-6],
                np.clip(qvel, -1.0, 1.0)[:, -6:],
                palm,
                hammer,
                rotation,
                target,
                nail_impact[:, None],
            ],
            axis=1,
        )
        goal_distance = _row_norms(target - goal)
        reward = 0.1 * _row_norms(palm - hammer)
        reward = reward - _row_norms(head - target)
        reward = reward - 10 * _row_norms(target - goal)
        reward = reward - 1e-2 * _row_norms(qvel)
        lifted = (hammer[:, 2] > 0.04) & (head[:, 2] > 0.04)
        reward = np.where(lifted, reward + 2, reward)
        reward = np.where(goal_distance < 0.020, reward + 25, reward)
        reward = np.where(goal_distance < 0.010, reward + 75, reward)
        return obs, reward, goal_distance < 0.01

    def _pen(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        b = self.bases[0]
        qpos, qvel, sites = self.qpos[idx], self.qvel[idx], self.site_xpos[idx]
        pen_length = np.array([self.bases[j].pen_length for j in idx])[:, None]
        tar_length = np.array([self.bases[j].tar_length for j in idx])[:, None]
        obj = self.xpos[idx, b.obj_body_id]
        desired = sites[:, b.eps_ball_site_id]
        obj_orien = (sites[:, b.obj_t_site_id] - sites[:, b.obj_b_site_id]) / pen_length
        desired_orien = (sites[:, b.tar_t_site_id] - sites[:, b.tar_b_site_id]) / tar_length
        obs = np.concatenate(
            [
                qpos[:, :-6],
                obj,
                qvel[:, -6:],
                obj_orien,
                desired_orien,
                obj - desired,
                obj_orien - desired_orien,
            ],
            axis=1,
        )
        goal_distance = _row_norms(obj - desired)
        similarity = _row_dots(obj_orien, desired_orien)
        reward = -goal_distance + similarity
        near = goal_distance < 0.075
        reward = np.where(near & (similarity > 0.9), reward + 10, reward)
        reward = np.where(near & (similarity > 0.95), reward + 50, reward)
        reward = np.where(obj[:, 2] < 0.075, reward - 5, reward)
        return obs, reward, near & (similarity > 0.95)

    def _relocate(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        b = self.bases[0]
        qpos, sites = self.qpos[idx], self.site_xpos[idx]
        obj = self.xpos[idx, b.obj_body_id]
        palm, target = sites[:, b.S_grasp_site_id], sites[:, b.target_obj_site_id]
        obs = np.concatenate([qpos[:, :-6], palm - obj, palm - target, obj - target], axis=1)
        goal_distance = _row_norms(obj - target)
        reward = 0.1 * _row_norms(palm - obj)
        lifted = obj[:, 2] > 0.04
        reward = np.where(lifted, reward + 1.0, reward)
        reward = np.where(lifted, reward + -0.5 * _row_norms(palm - target), reward)
        reward = np.where(lifted, reward + -0.5 * _row_norms(obj - target), reward)
        reward = np.where(goal_distance < 0.1, reward + 10.0, reward)
        reward = np.where(goal_distance < 0.05, reward + 20.0, reward)
        return obs, reward, goal_distance < 0.1
