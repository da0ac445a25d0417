"""Demonstrations of any task's shapes in a second: uniform random actions. For tests that need
a policy of a task (door, pen, hopper) without its expert data; the policy it trains is no good.
And Hopper episodes of random actions as a Minari dataset, written by Minari's own collector."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np

from poil.data.dataset import ExpertDataset
from poil.envs.tasks import get_task
from tests.pendulum import dataset_of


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


def write_minari_hopper(dataset_id: str, stop_at: tuple[int | None, ...] = (None, 5, None, 7)):
    """Hopper-v5 episodes with seeded random actions, written by minari's DataCollector.

    ``stop_at[e]`` = None runs episode e until it terminates (random actions make the hopper fall
    well before the 1000-step limit); an int cuts it after that many steps with a reset (or with
    create_dataset for the last one), which minari records as a truncation.
    """
    import minari

    env = minari.DataCollector(gym.make("Hopper-v5"))
    env.action_space.seed(0)
    for e, stop in enumerate(stop_at):
        env.reset(seed=100 + e)
        t = 0
        while True:
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            t += 1
            if terminated or truncated or (stop is not None and t == stop):
                break
        assert stop is not None or terminated, "random hopper was expected to fall"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = env.create_dataset(dataset_id, algorithm_name="random")
    env.close()
    return ds
