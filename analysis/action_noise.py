"""How much random action error does each task tolerate, and what does its expert score?

Rolls out the experts of the paper's tables (``poil.reproduce.experiments.MUJOCO`` for Table 1,
``ADROIT`` for Tables 2-4) with their deterministic
actions plus Gaussian noise of standard deviation ``sigma`` per component, in the action range
scaled to [-1, 1] (then clipped to the bounds), and prints the mean ± std of the episode return
per task and sigma. The noise is the random counterpart of a learned policy's error: sigma
0.085 is the root of the 0.0072 mean squared error that BC · H1ε's likelihood leaves on
Walker2d's demonstration states (``analysis/action_saturation.py``, docs/REPORT.md).

    python analysis/action_noise.py --experts EXPERTS_DIR [--sigmas 0 0.05 0.085 0.12]
    python analysis/action_noise.py --experts EXPERTS_DIR --tasks pen --sigmas 0 --episodes 100

Episode e resets with seed 1000 + e and draws its noise from ``default_rng(e)``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np

from poil.data.dataset import DataError
from poil.data.expert_files import load_expert_for
from poil.data.expert_policy import ExpertPolicy
from poil.envs.tasks import get_task
from poil.reproduce.experiments import ADROIT, MUJOCO

EXPERT_OF = {name: spec.expert for name, spec in {**MUJOCO, **ADROIT}.items()}


def episode_return(expert: ExpertPolicy, env: gym.Env, sigma: float, episode: int) -> float:
    low, high = env.action_space.low, env.action_space.high
    rng = np.random.default_rng(episode)
    obs, _ = env.reset(seed=1000 + episode)
    total, done = 0.0, False
    while not done:
        action = expert.mean_action(obs[None].astype(np.float32))[0]
        action = action + sigma * (high - low) / 2 * rng.standard_normal(action.shape)
        obs, reward, terminated, truncated, _ = env.step(np.clip(action, low, high))
        total += float(reward)
        done = terminated or truncated
    return total


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--experts", type=Path, required=True, help="the experts directory")
    p.add_argument("--sigmas", type=float, nargs="+", default=[0.0, 0.05, 0.085, 0.12])
    p.add_argument("--episodes", type=int, default=5)
    p.add_argument("--tasks", nargs="+", default=list(MUJOCO), choices=list(EXPERT_OF))
    a = p.parse_args()
    for task_name in a.tasks:
        task = get_task(task_name)
        try:
            expert = load_expert_for(a.experts / EXPERT_OF[task_name], task)
        except DataError as e:
            p.error(str(e))
        env = task.make_env()
        for sigma in a.sigmas:
            returns = [episode_return(expert, env, sigma, e) for e in range(a.episodes)]
            print(f"{task_name} sigma {sigma:g}: {np.mean(returns):.1f} ± {np.std(returns):.1f}")


if __name__ == "__main__":
    main()
