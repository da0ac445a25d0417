"""The evaluator against an oracle that shares none of its code: a hand-written loop over
``gymnasium.make`` and ``env.step``, with the task's protocol written out here from its sources
(gymnasium's Hopper-v5: 1000 steps, ends when it falls; D4RL's pen-v0: 100 steps, ends when the
pen's height drops below 0.075). A bug both of poil's stepping paths share (an episode going on
after ``terminated``, a reward dropped) passes a comparison of the two paths; not this one.

The policies are exact in float32 (an observation times a power of two, clipped), so the
oracle's numpy actions are bit for bit the jitted ones and the returns must be equal, not close.
"""

from __future__ import annotations

import gymnasium as gym
import jax.numpy as jnp
import numpy as np
import pytest

from poil.envs.tasks import get_task
from poil.evaluate.rollout import Evaluator
from poil.nets.policy import PolicySpec

EVAL_SEED, EPISODES = 10_000, 3
# One scale per member, each making every episode end early (Hopper falls, the pen drops).
SCALES = {
    "hopper": np.array([2.0, -4.0], np.float32),
    "pen": np.array([1024.0, -1024.0], np.float32),
}


def pen_dropped(env: gym.Env) -> bool:
    base = env.unwrapped
    return bool(base.data.xpos[base.obj_body_id][2] < 0.075)


def oracle(
    env_id: str, steps: int, scales: np.ndarray, extra_end=None
) -> tuple[np.ndarray, np.ndarray]:
    """(returns, lengths), members x episodes, from plain ``env.step`` calls."""
    if env_id.startswith("Adroit"):
        import gymnasium_robotics

        gym.register_envs(gymnasium_robotics)
    returns = np.zeros((len(scales), EPISODES))
    lengths = np.zeros((len(scales), EPISODES), np.int64)
    for m, scale in enumerate(scales):
        for e in range(EPISODES):
            env = gym.make(env_id, max_episode_steps=steps)
            obs, _ = env.reset(seed=EVAL_SEED + e)
            act = env.action_space.shape[0]
            while True:
                action = np.clip(obs.astype(np.float32)[:act] * scale, -1.0, 1.0)
                obs, reward, terminated, truncated, _ = env.step(action)
                returns[m, e] += reward
                lengths[m, e] += 1
                if terminated or (extra_end is not None and extra_end(env)) or truncated:
                    break
            env.close()
    return returns, lengths


def evaluate(task_name: str, batched: bool):
    task = get_task(task_name)
    env = task.make_env()
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    env.close()

    def policy(scale, obs, key):  # a member's first observations times its scale, clipped
        return jnp.clip(obs[..., :act_dim] * scale, -1.0, 1.0)

    scales = SCALES[task_name]
    spec = PolicySpec(obs_dim, act_dim)
    evaluator = Evaluator(
        task, spec, len(scales), EPISODES, EVAL_SEED, policy=policy, batched=batched
    )
    try:
        result = evaluator(jnp.asarray(scales))
    finally:
        evaluator.close()
    return result.returns, result.lengths


@pytest.mark.parametrize("batched", [True, False], ids=["batched", "env.step"])
def test_hopper_returns_and_lengths_equal_a_plain_gymnasium_loop(batched):
    want_returns, want_lengths = oracle("Hopper-v5", 1000, SCALES["hopper"])
    assert (want_lengths < 1000).all()  # every episode falls: lengths at the first terminated
    returns, lengths = evaluate("hopper", batched)
    np.testing.assert_array_equal(lengths, want_lengths)
    np.testing.assert_array_equal(returns, want_returns)


@pytest.mark.parametrize("batched", [True, False], ids=["batched", "env.step"])
def test_pen_returns_and_lengths_equal_a_plain_loop_that_ends_at_the_drop(batched):
    want_returns, want_lengths = oracle("AdroitHandPen-v1", 100, SCALES["pen"], pen_dropped)
    assert (want_lengths < 100).all()  # every episode ends at the drop, before the time limit
    returns, lengths = evaluate("pen", batched)
    np.testing.assert_array_equal(lengths, want_lengths)
    np.testing.assert_array_equal(returns, want_returns)
