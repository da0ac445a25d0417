"""Demonstrations of any task's shapes in a second: uniform random actions. For tests that need
a policy of a task (door, pen, hopper) without its expert data; the policy it trains is no good."""

from __future__ import annotations

import numpy as np

from pendulum import dataset_of
from poil.data.dataset import ExpertDataset
from poil.envs.tasks import get_task


def random_demonstrations(task_name: str, steps: int, seed: int = 0) -> ExpertDataset:
    """``steps`` transitions of uniform random actions on the task's environment; episode i
    resets with seed + i, and the last one, cut short at ``steps``, is marked truncated."""
    env = get_task(task_name).make_env()
    env.action_space.seed(seed)
    cols: dict[str, list] = {k: [] for k in ("obs", "act", "next", "rew", "term", "trunc")}
    starts: list[int] = []
    done = True
    while len(cols["obs"]) < steps:
        if done:
            starts.append(len(cols["obs"]))
            obs, _ = env.reset(seed=seed + len(starts) - 1)
        action = env.action_space.sample().astype(np.float32)
        nxt, reward, terminated, truncated, _ = env.step(action)
        truncated = truncated or len(cols["obs"]) == steps - 1
        for k, v in zip(cols, (obs, action, nxt, reward, terminated, truncated), strict=True):
            cols[k].append(v)
        obs, done = nxt, terminated or truncated
    env.close()
    return dataset_of(cols, starts, f"tests/random_demos.py random actions on {task_name}")
