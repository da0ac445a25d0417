"""Where ``poil collect``'s time goes beside the simulator, each part measured on its own.

    python benchmarks/collect_overhead.py --expert ../shared/experts/adroit/door.npz --task door

Prints, for one worker (pin it with ``taskset -c 1`` on a quiet machine):

* ``interleaved``: replaying the same episodes through 1, 2, 4 and 8 environments stepped in
  turn, best of ``--repeats`` against one environment (the cost of interleaving, their making
  included);
* ``writer_ms_per_episode``: minari's writing of those episodes;
* ``expert_us``: one sampled expert call for 1 and 8 rows.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np


def interleaved(
    task_name: str, actions: list[np.ndarray], counts: tuple[int, ...], repeats: int
) -> dict[int, float]:
    """Best replay time of ``actions`` (one array per episode) through each count of
    environments stepped in turn, against one environment's."""
    from poil.envs.tasks import get_task

    task = get_task(task_name)

    def replay(n: int) -> float:
        t0 = time.perf_counter()
        envs = [task.make_env() for _ in range(n)]
        for k in range(0, len(actions), n):
            group = actions[k : k + n]
            for j in range(len(group)):
                envs[j].reset(seed=k + j)
            for t in range(max(len(a) for a in group)):
                for j, a in enumerate(group):
                    if t < len(a):
                        envs[j].step(a[t])
        return time.perf_counter() - t0

    best = {n: min(replay(n) for _ in range(repeats)) for n in counts}
    return {n: best[n] / best[1] for n in counts}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--expert", required=True)
    parser.add_argument("--task", required=True)
    parser.add_argument("--episodes", type=int, default=60)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()

    from poil.data import collect as collect_module
    from poil.data import expert_rollout
    from poil.data.expert_files import load_expert
    from poil.envs.tasks import get_task

    task = get_task(args.task)
    task.make_env().close()  # imports and registration, paid once
    expert = load_expert(args.expert)
    buffers: list = []
    expert_rollout.rollout_episodes(
        task, expert, range(args.episodes), "sample", 0, buffers.extend, False
    )
    with tempfile.TemporaryDirectory() as tmp, collect_module._minari_datasets_path(Path(tmp)):
        write = collect_module.DatasetWriter("bench/writer-v0", task, dict(algorithm_name="bench"))
        write(buffers[:1])  # creation apart
        t0 = time.perf_counter()
        write(buffers[1:])
        writer_ms = (time.perf_counter() - t0) / (len(buffers) - 1) * 1e3

    def expert_us(rows: int, calls: int = 3000) -> float:
        obs, noise = np.zeros((rows, expert.obs_dim)), np.zeros((rows, expert.act_dim))
        lanes = [expert_rollout._Lane(None, 1) for _ in range(rows)]
        for j, lane in enumerate(lanes):
            lane.rng = np.random.default_rng([0, j])
        space = task.make_env().action_space
        t0 = time.perf_counter()
        for _ in range(calls):
            expert_rollout._expert_actions(expert, "sample", obs, lanes, noise, space)
        return (time.perf_counter() - t0) / calls * 1e6

    out = {
        "task": args.task,
        "episodes": args.episodes,
        "steps": int(sum(len(b.rewards) for b in buffers)),
        "interleaved": interleaved(
            args.task, [b.actions for b in buffers], (1, 2, 4, 8), args.repeats
        ),
        "writer_ms_per_episode": writer_ms,
        "expert_us": {n: expert_us(n) for n in (1, 8)},
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
