"""``make demo``: POIL and BC from one demonstration, 3 seeds each, evaluated, in a few minutes.

Until poil ships an embedded expert of its own, the demonstration is made here, with no data
step and no network: a hand-tuned linear state-feedback controller balances
``InvertedPendulum-v5`` (action bounds +-3, so the action rescaling is exercised too) and one
1000-step episode of it is the expert data. The controller alone holds the pole so still that its
states span almost nothing; so the episode is driven with Gaussian noise added to the executed
action (std ``NOISE``) while the recorded label is the controller's own action, the usual way
to make a narrow expert's demonstrations informative (DART, Laskey et al. 2017).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from poil.cli import format_summary
from poil.data.dataset import ExpertDataset
from poil.data.loaders import save_npz
from poil.tasks import get_task
from poil.train.run import TrainConfig, train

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
    return ExpertDataset(
        observations=np.asarray(cols["obs"], np.float32),
        actions=np.asarray(cols["act"], np.float32),
        next_observations=np.asarray(cols["next"], np.float32),
        rewards=np.asarray(cols["rew"], np.float32),
        terminations=np.asarray(cols["term"], bool),
        truncations=np.asarray(cols["trunc"], bool),
        episode_starts=np.asarray(starts, np.int64),
        source=f"poil.demo linear controller on {DEMO_TASK}",
    )


def run_demo(out: Path = Path("runs/demo"), steps: int = 5_000, seeds: int = 3) -> list[dict]:
    out.mkdir(parents=True, exist_ok=True)
    data_path = out / "demonstration.npz"
    if not data_path.exists():
        save_npz(controller_demonstrations(), data_path)
    summaries = []
    for algo, extra in (("poil", {"beta": (0.2,), "lam": (0.0,)}), ("bc", {})):
        cfg = TrainConfig(
            algo=algo,
            task=DEMO_TASK,
            dataset=str(data_path),
            traj=1,
            steps=steps,
            seeds=seeds,
            eval_every=1_000,
            eval_dense_every=500,
            eval_dense_window=5_000,
            eval_episodes=5,
            **extra,
        )
        t0 = time.perf_counter()
        summary = train(cfg, out / algo, resume=True)
        print(format_summary(summary))
        print(f"({algo}: {time.perf_counter() - t0:.0f} s)\n")
        summaries.append(summary)
    return summaries


def main() -> None:
    print(f"poil demo: POIL (beta 0.2, lambda 0) and BC from one {DEMO_TASK} demonstration\n")
    run_demo()


if __name__ == "__main__":
    main()
