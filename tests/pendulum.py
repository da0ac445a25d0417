"""A demonstration the tests make themselves, in a second: a linear controller on InvertedPendulum.

A hand-tuned linear state-feedback controller balances ``InvertedPendulum-v5`` (action bounds
+-3, so the action rescaling is exercised too). The controller alone holds the pole so still that
its states span almost nothing; so the episode is driven with Gaussian noise added to the
executed action (std ``NOISE``) while the recorded label is the controller's own action (DART,
Laskey et al. 2017).
"""

from __future__ import annotations

import numpy as np

from poil.data.dataset import ExpertDataset
from poil.envs.tasks import get_task
from poil.training.run import TrainConfig

DEMO_TASK = "InvertedPendulum-v5"
GAINS = np.array([1.0, 10.0, 1.0, 1.0])  # force = K . (x, theta, x_dot, theta_dot), clipped
NOISE = 0.5


def controller_demonstrations(episodes: int = 1, seed: int = 0) -> ExpertDataset:
    """Episodes of the linear controller; episode i resets with seed + i."""
    env = get_task(DEMO_TASK).make_env()
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high
    cols: dict[str, list] = {k: [] for k in ("obs", "act", "next", "rew", "term", "trunc")}
    starts = []
    for i in range(episodes):
        starts.append(len(cols["obs"]))
        obs, _ = env.reset(seed=seed + i)
        while True:
            action = np.clip(np.array([GAINS @ obs]), low, high).astype(np.float32)
            executed = np.clip(action + NOISE * rng.normal(size=action.shape), low, high)
            nxt, reward, terminated, truncated, _ = env.step(executed.astype(np.float32))
            for k, v in zip(cols, (obs, action, nxt, reward, terminated, truncated), strict=True):
                cols[k].append(v)
            obs = nxt
            if terminated or truncated:
                break
    env.close()
    return dataset_of(cols, starts, f"tests/pendulum.py linear controller on {DEMO_TASK}")


def dataset_of(cols: dict[str, list], starts: list[int], source: str) -> ExpertDataset:
    """The ``ExpertDataset`` of transitions gathered column by column (obs, act, next, rew,
    term, trunc) with their episodes' first rows."""
    return ExpertDataset(
        observations=np.asarray(cols["obs"], np.float32),
        actions=np.asarray(cols["act"], np.float32),
        next_observations=np.asarray(cols["next"], np.float32),
        rewards=np.asarray(cols["rew"], np.float32),
        terminations=np.asarray(cols["term"], bool),
        truncations=np.asarray(cols["trunc"], bool),
        episode_starts=np.asarray(starts, np.int64),
        source=source,
    )


def tiny_config(dataset: str, **kw) -> TrainConfig:
    """A training run of seconds on ``dataset`` (POIL, traj 1, 2 seeds); ``kw`` overrides."""
    base = dict(
        algo="poil",
        task=DEMO_TASK,
        dataset=dataset,
        traj=1,
        steps=60,
        seeds=2,
        hidden=(16,),
        batch_size=16,
        chunk=20,
        eval_every=20,
        eval_dense_every=0,
        eval_episodes=2,
    )
    return TrainConfig.build(**{**base, **kw})


def train_args(demo_path, out, *extra) -> list[str]:
    """``poil train`` of a run of seconds on ``demo_path`` (POIL, two seeds x two betas, 40
    steps) into ``out``, then ``extra``: the command line's ``tiny_config``."""
    return [
        "train",
        "--algo",
        "poil",
        "--task",
        DEMO_TASK,
        "--dataset",
        demo_path,
        "--traj",
        "1",
        "--steps",
        "40",
        "--seeds",
        "2",
        "--beta",
        "0.2",
        "0.5",
        "--hidden",
        "8",
        "--batch-size",
        "8",
        "--chunk",
        "20",
        "--eval-every",
        "20",
        "--eval-dense-every",
        "0",
        "--eval-episodes",
        "1",
        "--no-progress",
        "--out",
        str(out),
        *extra,
    ]
