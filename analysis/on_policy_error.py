"""How far from the demonstration does a trained policy go, and how wrong is it there?

For each member of a finished ``poil train`` run: rolls its deterministic policy out, asks the
expert (``--expert``: the one that made the run's dataset; ``poil collect`` records it in the
dataset's metadata) for its deterministic action on every state the policy visits, and prints
one JSON line with

* ``return``, ``length``: the rollouts' mean return and episode length;
* ``mse_on_demo``: the mean squared error to the expert's actions on the demonstration's own
  states (``analysis/action_saturation.py``'s figure), and ``mse_on_policy`` on the visited ones;
* ``distance``: each visited state's distance to its nearest demonstration state (root mean
  square over components, in units of the demonstration's per-component std), as its median
  and the step at which an episode first goes beyond ``--far`` (``first_far``, median over
  episodes; the episode's length where it never does);
* ``bins``: per distance bin, the fraction of visited states in it and the squared error there.

Actions are compared in the action range scaled to [-1, 1]. Episode e resets with seed 1000 + e.

    python analysis/on_policy_error.py RUN_DIR [RUN_DIR ...] --expert EXPERT_NPZ
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import gymnasium as gym
import numpy as np

from poil.algos.memories import nearest_index
from poil.data import minari_dataset_dir
from poil.data.collect import recorded_expert_sha256
from poil.data.dataset import DataError
from poil.data.expert_files import load_expert_for
from poil.data.expert_policy import ExpertPolicy
from poil.nets.policy import normalize_action
from poil.policy import Policy
from poil.policy.run_eval import load_run_policies

BINS = (0.0, 0.25, 0.5, 1.0, 2.0, np.inf)


def nearest_distance(states: np.ndarray, demo: np.ndarray, std: np.ndarray) -> np.ndarray:
    """Each state's RMS distance (in units of ``std``) to its nearest row of ``demo``."""
    x, d = states / std, demo / std
    nearest = d[nearest_index(x, d)]  # MCNN's blocked search
    return np.sqrt(np.mean((x - nearest) ** 2, axis=1))


def rollout(
    policy: Policy, expert: ExpertPolicy, env: gym.Env, episode: int
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """One deterministic episode: its return, visited states, the policy's and the expert's
    actions on them."""
    obs, _ = env.reset(seed=1000 + episode)
    states, ours, theirs, total, done = [], [], [], 0.0, False
    while not done:
        action = policy.act(obs)
        states.append(obs)
        ours.append(action)
        theirs.append(expert.mean_action(obs[None].astype(np.float32))[0])
        obs, reward, terminated, truncated, _ = env.step(action)
        total += float(reward)
        done = terminated or truncated
    return total, np.asarray(states), np.asarray(ours), np.asarray(theirs)


def member_row(
    policy: Policy,
    expert: ExpertPolicy,
    env: gym.Env,
    demo: np.ndarray,
    demo_actions: np.ndarray,
    episodes: int,
    far: float,
) -> dict[str, object]:
    def scaled(a: np.ndarray) -> np.ndarray:
        return np.asarray(normalize_action(policy.params, a))

    std = demo.std(0) + 1e-6
    on_demo = np.mean((scaled(policy.act(demo)) - scaled(demo_actions)) ** 2)
    returns, lengths, first_far, dist, err = [], [], [], [], []
    for e in range(episodes):
        ret, states, ours, theirs = rollout(policy, expert, env, e)
        d = nearest_distance(states, demo, std)
        beyond = np.flatnonzero(d > far)
        returns.append(ret)
        lengths.append(len(states))
        first_far.append(int(beyond[0]) if beyond.size else len(states))
        dist.append(d)
        err.append(np.mean((scaled(ours) - scaled(theirs)) ** 2, axis=1))
    d, sq = np.concatenate(dist), np.concatenate(err)
    which = np.digitize(d, BINS[1:-1])
    bins = {
        f"{lo:g}-{hi:g}": {
            "fraction": round(float(np.mean(which == i)), 3),
            "mse": round(float(sq[which == i].mean()), 4) if np.any(which == i) else None,
        }
        for i, (lo, hi) in enumerate(zip(BINS[:-1], BINS[1:], strict=True))
    }
    return {
        "return": round(float(np.mean(returns)), 1),
        "length": round(float(np.mean(lengths)), 1),
        "mse_on_demo": round(float(on_demo), 4),
        "mse_on_policy": round(float(sq.mean()), 4),
        "distance_median": round(float(np.median(d)), 3),
        "first_far": int(np.median(first_far)),
        "bins": bins,
    }


def check_made_by(dataset: str, expert: ExpertPolicy) -> None:
    """Refuse an expert other than the one a ``poil collect`` dataset records (by sha256);
    data poil did not collect records none and is not checked."""
    recorded = recorded_expert_sha256(minari_dataset_dir(dataset))
    if recorded is not None and recorded != expert.sha256:
        raise DataError(
            f"{expert.path}: not the expert {dataset} was collected from (sha256 "
            f"{expert.sha256[:16]}..., the dataset recorded {recorded[:16]}...)"
        )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("run_dirs", type=Path, nargs="+")
    p.add_argument("--expert", type=Path, required=True, help="the dataset's expert (npz)")
    p.add_argument("--episodes", type=int, default=3)
    p.add_argument("--far", type=float, default=1.0, help="distance counted as off the data")
    a = p.parse_args()
    for run_dir in a.run_dirs:
        cfg, task, data, policies = load_run_policies(run_dir)
        try:
            expert = load_expert_for(a.expert, task)
            check_made_by(cfg.dataset, expert)
        except DataError as e:
            p.error(str(e))
        env = task.make_env()
        demo = np.asarray(data.observations, np.float64)
        demo_actions = np.asarray(data.actions, np.float64)
        for policy in policies:
            row = member_row(policy, expert, env, demo, demo_actions, a.episodes, a.far)
            print(
                json.dumps(
                    {
                        "run": run_dir.name,
                        "algo": cfg.algo,
                        "task": cfg.task,
                        "head": cfg.head,
                        "tanh_eps": cfg.tanh_eps,
                        "seed": policy.member["seed"],
                        **row,
                    }
                )
            )


if __name__ == "__main__":
    main()
