"""The data an experiment's groups train on: collected once per (expert, task, episodes,
actions, seed) with ``poil collect`` into the Minari root, checked against the expert it came
from, and reused."""

from __future__ import annotations

import hashlib
import shutil
import tempfile
from pathlib import Path

from poil.data.collect import collect, is_complete, recorded_expert_sha256
from poil.data.expert_files import EXPERTS_ENV, require_experts
from poil.data.loaders import minari_root
from poil.devices import available_cores
from poil.io import try_lock
from poil.reproduce.experiments import (
    Cell,
    Scale,
)


def _episodes(cell: Cell, scale: Scale) -> int:
    return scale.demos_trained(cell.data.episodes)


def scaled_dataset_id(cell: Cell, scale: Scale) -> str:
    """The Minari id of the cell's dataset at ``scale`` (fewer episodes where it caps them)."""
    spec = cell.data
    return spec.dataset_id.replace(f"-{spec.episodes}ep-", f"-{_episodes(cell, scale)}ep-")


def data_lock_path(dataset_dir: Path) -> Path:
    """The lock a process holds while it collects ``dataset_dir``."""
    name = hashlib.sha256(str(Path(dataset_dir).resolve()).encode()).hexdigest()[:16]
    return Path(tempfile.gettempdir()) / f"poil-data-{name}.lock"


def ensure_data(
    cell: Cell, scale: Scale, experts: Path | None, data_root: Path | None, wait: bool = True
) -> str | None:
    """The cell's dataset directory, collected from ``experts`` the first time (a dataset
    already there needs no experts); None, with ``wait`` False, when another process is
    collecting it."""
    episodes = _episodes(cell, scale)
    spec = cell.data
    dataset_id = scaled_dataset_id(cell, scale)
    root = minari_root(None if data_root is None else str(data_root))
    target = root / dataset_id
    # Two processes of one queue (one per core) must not collect the same dataset at once.
    lock = try_lock(data_lock_path(target), wait=wait)
    if lock is None:
        return None
    try:
        if not collected(target, episodes):
            if target.exists():  # a collection a kill cut off: its cleanup never ran
                shutil.rmtree(target)
            _collect(cell, episodes, experts, root, dataset_id)
        elif experts is not None:
            check_expert(target, experts / spec.expert)
    finally:
        lock.close()
    return str(target)


def check_expert(target: Path, expert: Path) -> None:
    """A dataset collected before is used only if the expert file behind it is the same one
    (by content: the sha256 the collection recorded)."""
    from poil.data.dataset import DataError

    recorded = recorded_expert_sha256(target)
    if expert.is_file():
        found = hashlib.sha256(expert.read_bytes()).hexdigest()
        if found != recorded:
            raise DataError(
                f"{expert}: expert file changed since {target} was collected from it (sha256 "
                f"{found[:16]}..., the dataset recorded {str(recorded)[:16]}"
                "...); delete the dataset to collect it again, or put the original expert back"
            )


def collect_all(
    cells: list[Cell], scale: Scale, experts: Path | None, data_root: Path | None
) -> list[str]:
    """Each cell's dataset directory (see ``ensure_data``). Datasets another process is
    collecting are passed over and waited for last, so that processes of one queue collect
    different datasets at once instead of queueing behind each other."""
    found: list[str | None] = [ensure_data(c, scale, experts, data_root, wait=False) for c in cells]
    return [
        d if d is not None else str(ensure_data(c, scale, experts, data_root))
        for c, d in zip(cells, found, strict=True)
    ]


def collected(target: Path, episodes: int) -> bool:
    """Whether ``target`` holds a whole ``poil collect`` dataset of ``episodes`` episodes."""
    return is_complete(target, episodes)


def _collect(cell: Cell, episodes: int, experts: Path | None, root: Path, dataset_id: str) -> None:
    """Roll the cell's expert out into ``root / dataset_id``."""
    spec = cell.data
    folder = require_experts(experts, f"collecting {dataset_id} for {cell.task}")
    expert = folder / spec.expert
    if not expert.is_file():
        raise FileNotFoundError(
            f"{expert}: expert file for {cell.task} not found (--experts DIR or "
            f"{EXPERTS_ENV}=DIR: the folder holding {spec.expert})"
        )
    collect(
        str(expert),
        spec.task,
        episodes=episodes,
        actions=spec.actions,
        seed=spec.seed,
        dataset_id=dataset_id,
        root=str(root),
        workers=available_cores(),  # episode i's seeds do not depend on the split
        progress=False,
    )
