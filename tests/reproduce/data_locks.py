"""Data another process of the queue is collecting: its lock held, two datasets of which one is
busy, and a wait on a worker thread."""

from __future__ import annotations

from pathlib import Path

from poil.io import try_lock
from poil.reproduce import experiments as ex
from poil.reproduce.data import data_lock_path


def hold_data_lock(dataset_dir: Path):
    """Hold the lock a process collecting ``dataset_dir`` holds."""
    held = try_lock(data_lock_path(dataset_dir))
    assert held is not None
    return held


def two_datasets(monkeypatch):
    """Two BC cells on Hopper whose datasets differ (collection seeds 7 and 8)."""
    busy, free = (
        ex.Cell(
            "pair",
            f"BC s{s}",
            "bc",
            "hopper",
            ex.DataSpec("mujoco/hopper.npz", "hopper", 1, "mean", s),
            traj=1,
        )
        for s in (7, 8)
    )
    monkeypatch.setitem(ex.EXPERIMENTS, "pair", ex.Experiment("pair", "-", "pair", (busy, free)))
    return busy, free


def wait_for(condition, worker, seconds: float = 120.0) -> None:
    """Until ``condition()`` holds or the ``worker`` thread ends, ``seconds`` at most."""
    for _ in range(int(seconds * 10)):
        if condition() or not worker.is_alive():
            return
        worker.join(0.1)
