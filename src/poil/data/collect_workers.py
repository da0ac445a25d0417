"""Collection across spawned worker processes: each rolls its share of the episodes out
(:mod:`poil.data.expert_rollout`) and the parent writes them in episode order as they arrive."""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable
from pathlib import Path
from typing import Any

from poil.data import expert_rollout
from poil.data.dataset import DataError
from poil.data.expert_policy import ExpertPolicy
from poil.data.expert_rollout import ActionMode, quiet_minari, rollout_episodes
from poil.envs.tasks import Task, get_task
from poil.io import file_sha256

WORKER_BATCH = 16
"""Episodes a collection worker sends the writer at a time."""


def collect_part(
    expert: ExpertPolicy,
    task_name: str,
    indices: list[int],
    mode: ActionMode,
    seed: int,
    queue: Any,
    progress: bool,
    position: int,
) -> None:
    """Worker: roll ``indices`` out and put ``("episodes", [(index, buffer), ...])`` on
    ``queue`` as they finish, then ``("done", position)``; ``("error", text)`` if it fails."""
    import traceback

    try:
        # The parent's expert, pickled: a format a higher layer registered needs no import here.
        if not Path(expert.path).is_file():
            raise DataError(f"{expert.path}: file not found")
        if file_sha256(Path(expert.path)) != expert.sha256:
            raise DataError(f"{expert.path}: expert changed while collecting (sha256 differs)")

        def send(buffers: list[Any]) -> None:
            queue.put(("episodes", [(b.seed - seed, b) for b in buffers]))

        task = get_task(task_name)
        with quiet_minari():
            rollout_episodes(
                task, expert, indices, mode, seed, send, progress, position, flush=WORKER_BATCH
            )
        queue.put(("done", position))
    except BaseException:
        queue.put(("error", traceback.format_exc()))
        raise


def collect_in_workers(
    task: Task,
    expert: ExpertPolicy,
    episodes: int,
    actions: ActionMode,
    seed: int,
    write: Callable[[list[Any]], None],
    workers: int,
    progress: bool,
) -> None:
    """Episodes rolled out by ``workers`` spawned processes (episode i by worker i mod workers,
    so that they finish at about the same pace) and written here, in episode order, as they
    arrive: nothing is written twice, and the writer holds only the episodes that wait for an
    earlier one."""
    import queue as queues

    ctx = mp.get_context("spawn")  # not fork: the parent may hold jax / MuJoCo threads
    channel = ctx.Queue(maxsize=4 * workers)  # a lagging writer holds the workers back
    procs = [
        ctx.Process(
            target=collect_part,
            args=(
                expert,
                task.name,
                list(range(k, episodes, workers)),
                actions,
                seed,
                channel,
                progress,
                k,
            ),
            daemon=True,
        )
        for k in range(workers)
    ]
    for proc in procs:
        proc.start()
    waiting: dict[int, Any] = {}
    ready: list[Any] = []
    next_index, finished = 0, 0
    try:
        while next_index < episodes or finished < workers:
            try:
                kind, payload = channel.get(timeout=1.0)
            except queues.Empty:
                dead = [p for p in procs if p.exitcode not in (None, 0)]
                if dead:
                    raise RuntimeError(
                        f"collect: a worker process died (exit code {dead[0].exitcode}). Spawned "
                        "workers re-import the main module: a script that calls "
                        "collect(workers>1) must do so under `if __name__ == '__main__':`"
                    ) from None
                continue
            if kind == "error":
                last = payload.strip().splitlines()[-1]
                raise RuntimeError(f"collect: a worker failed: {last}\n{payload}")
            if kind == "done":
                finished += 1
                continue
            waiting.update(payload)
            while next_index in waiting:
                ready.append(waiting.pop(next_index))
                next_index += 1
            if len(ready) >= expert_rollout.FLUSH_EPISODES or (ready and next_index == episodes):
                write(ready)
                ready = []
    finally:
        for proc in procs:
            if proc.is_alive():
                proc.terminate()
            proc.join()
