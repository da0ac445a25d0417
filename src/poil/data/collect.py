"""Make a Minari dataset by rolling an expert policy out in a task's environment.

Written with Minari's own API (``create_dataset_from_buffers``, with the arrays, infos and episode
attrs its ``DataCollector(record_infos=True)`` records), so ``minari.load_dataset(dataset_id)``
reads it and :func:`poil.data.loaders.load_dataset` flattens it. The episodes are rolled out by
:mod:`poil.data.expert_rollout`, across worker processes by :mod:`poil.data.collect_workers`.
"""

from __future__ import annotations

import contextlib
import json
import os
import shlex
import shutil
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from poil.data.collect_workers import collect_in_workers
from poil.data.dataset import DataError
from poil.data.expert_files import load_expert_for
from poil.data.expert_policy import ExpertPolicy
from poil.data.expert_rollout import ActionMode, quiet_minari, rollout_episodes
from poil.data.loaders import minari_root
from poil.envs.tasks import Task, get_task
from poil.io import check_writable
from poil.provenance import package_versions

VERSIONED_PACKAGES = ("gymnasium", "gymnasium-robotics", "mujoco", "minari", "numpy", "poil")


# Pinned in the dataset's `requirements`, which minari checks in recover_environment().
REQUIRED_PACKAGES = ("gymnasium", "gymnasium-robotics", "mujoco")


def _versions() -> dict[str, str]:
    """The versions a dataset records: the packages that decide its numbers."""
    installed = package_versions()
    return {name: installed.get(name) or "not installed" for name in VERSIONED_PACKAGES}


@contextlib.contextmanager
def _minari_datasets_path(root: Path) -> Iterator[None]:
    """Point minari at ``root`` for the duration: its writers only read $MINARI_DATASETS_PATH."""
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


class DatasetWriter:
    """Appends episode buffers to one minari dataset, created with the first of them, and keeps
    each episode's attrs as minari's DataCollector writes them (its reward statistics and the
    reset seed) for :meth:`finish`."""

    def __init__(self, dataset_id: str, task: Task, create_kwargs: dict[str, Any]) -> None:
        self.dataset_id, self.task, self.create_kwargs = dataset_id, task, create_kwargs
        self.dataset = None
        self.metadata: list[dict[str, Any]] = []

    def __call__(self, buffers: list[Any]) -> None:
        import minari
        from minari.data_collector.callbacks import EpisodeMetadataCallback

        callback = EpisodeMetadataCallback()
        self.metadata += [{**callback({"rewards": b.rewards}), "seed": b.seed} for b in buffers]

        if self.dataset is None:
            env = self.task.make_env()
            try:
                self.dataset = minari.create_dataset_from_buffers(
                    self.dataset_id, buffers, env=env, **self.create_kwargs
                )
            finally:
                env.close()
        else:
            self.dataset.update_dataset_from_buffer(buffers)

    def finish(self) -> None:
        self.dataset.storage.update_episode_metadata(self.metadata)


def _check_dataset_id(dataset_id: str) -> None:
    from minari.dataset.minari_dataset import parse_dataset_id

    try:
        parse_dataset_id(dataset_id)
    except (ValueError, TypeError) as e:  # TypeError: minari's int(None) for a missing -vN
        raise DataError(
            f"{dataset_id}: dataset id: expected (namespace/)name-v<version>, e.g. "
            f"poil/hopper/expert-v0, got {dataset_id!r}"
        ) from e


def _metadata(target: Path) -> dict[str, Any] | None:
    """A dataset directory's ``data/metadata.json``, None where it cannot be read."""
    try:
        meta = json.loads((Path(target) / "data" / "metadata.json").read_text())
    except (OSError, ValueError):
        return None
    return meta if isinstance(meta, dict) else None


def is_complete(target: Path, episodes: int | None = None) -> bool:
    """Whether ``target`` holds a whole ``collect`` dataset (of ``episodes`` episodes, if
    given): its "poil" metadata is written last, after every episode."""
    meta = _metadata(target)
    return (
        meta is not None
        and "poil" in meta
        and (episodes is None or meta.get("total_episodes") == episodes)
    )


def recorded_expert_sha256(target: Path) -> str | None:
    """The sha256 of the expert file a ``collect`` dataset directory was made from, as its
    metadata recorded it; None for data ``collect`` did not make."""
    poil = (_metadata(target) or {}).get("poil")
    return poil.get("expert_sha256") if isinstance(poil, dict) else None


def _check_collect_args(actions: str, episodes: int, seed: int) -> None:
    """Refuse a bad ``actions``, ``episodes`` or ``seed`` before any work."""
    if actions not in ("sample", "mean"):
        raise DataError(f"collect: actions: expected 'sample' or 'mean', got {actions!r}")
    if episodes < 1:
        raise DataError(f"collect: episodes: expected >= 1, got {episodes}")
    if seed < 0:
        raise DataError(f"collect: seed: expected >= 0 (numpy and env seeds), got {seed}")


def _prepare_target(dataset_id: str, root: str | None, overwrite: bool) -> tuple[Path, Path]:
    """Check the id and the root, clear what a former collection left at the dataset's folder;
    returns the (absolute) root and the dataset's folder in it."""
    _check_dataset_id(dataset_id)
    base = minari_root(root).absolute()  # minari joins a relative root twice
    target = base / dataset_id
    if target.exists():
        if not overwrite and is_complete(target):
            raise DataError(
                f"{dataset_id}: dataset already exists at {target}; pass --overwrite (or "
                "another --out)"
            )
        shutil.rmtree(target)  # replaced, or a collection a kill cut off (never finished)
    check_writable(base, "--data-root")  # before the rollouts, not after them
    base.mkdir(parents=True, exist_ok=True)
    return base, target


def _collect_command(
    expert_path: str,
    task_name: str,
    episodes: int,
    actions: ActionMode,
    seed: int,
    dataset_id: str,
    root: str | None,
) -> str:
    """The ``poil collect`` command line that makes this dataset, shell-quoted."""
    return " ".join(
        ["poil", "collect", "--expert", shlex.quote(str(expert_path)), "--task", task_name]
        + ["--episodes", str(episodes), "--actions", actions, "--seed", str(seed)]
        + ["--out", shlex.quote(dataset_id)]
        + (["--data-root", shlex.quote(str(root))] if root is not None else [])
    )


@dataclass(frozen=True)
class _Provenance:
    """How a collected dataset was made: what its description and its metadata say."""

    task: Task
    expert: ExpertPolicy
    expert_path: str
    episodes: int
    actions: ActionMode
    seed: int
    command: str
    versions: dict[str, str]

    def description(self) -> str:
        """The dataset's minari ``description``: task, expert, action mode, seeding, command
        and versions."""
        task, expert, seed = self.task, self.expert, self.seed
        how = (
            "actions sampled from the expert's Gaussian and clipped to the action bounds; "
            "infos/action_mean and infos/action_log_std hold the Gaussian"
            if self.actions == "sample"
            else "deterministic (mean) expert actions"
        )
        pen = ", ends when the pen drops (D4RL pen-v0)" if task.terminate_on_pen_drop else ""
        return (
            f"{self.episodes} expert episodes of task {task.name} ({task.env_id}, "
            f"max_episode_steps {task.max_episode_steps}{pen}), expert {expert.variant} file "
            f"{self.expert_path} (sha256 {expert.sha256}), {how}. Episode i: "
            f"env.reset(seed={seed} + i), noise numpy.random.default_rng([{seed}, i]). "
            f"Command: {self.command}. Versions: "
            + ", ".join(f"{k} {v}" for k, v in self.versions.items())
        )

    def metadata(self) -> dict[str, Any]:
        """The metadata written last, after every episode: the "poil" provenance and the
        task's reference scores."""
        task, expert = self.task, self.expert
        extra: dict[str, Any] = {
            "poil": {
                "expert_path": str(Path(self.expert_path).resolve()),
                "expert_sha256": expert.sha256,
                "expert_kind": expert.kind,
                "expert_variant": expert.variant,
                "task": task.name,
                "env_id": task.env_id,
                "max_episode_steps": task.max_episode_steps,
                "terminate_on_pen_drop": task.terminate_on_pen_drop,
                "actions": self.actions,
                "seed": self.seed,
                "episodes": self.episodes,
                "command": self.command,
                "versions": self.versions,
            }
        }
        if task.ref_min is not None and task.ref_max is not None:
            # Set after creation, not through create_dataset(ref_*=...): given ref_max_score,
            # minari gym.make()s the env from its spec, which cannot recreate pen's
            # PenDropTermination wrapper. Same keys, so minari.get_normalized_score works.
            extra.update(
                ref_min_score=float(task.ref_min),
                ref_max_score=float(task.ref_max),
                ref_score_source=task.ref_source,
            )
        return extra


def collect(
    expert_path: str,
    task_name: str,
    *,
    episodes: int,
    actions: ActionMode,
    seed: int,
    dataset_id: str,
    root: str | None = None,
    workers: int = 1,
    progress: bool = True,
    overwrite: bool = False,
) -> str:
    """Roll the expert out for ``episodes`` episodes and write Minari dataset ``dataset_id``.

    ``actions="sample"``: draw from the expert's Gaussian, clip to the bounds, and store the
    Gaussian as ``infos/action_mean`` and ``infos/action_log_std`` (as D4RL's Adroit data did);
    ``"mean"``: the deterministic action. With ``workers > 1`` episodes are rolled out in spawned
    processes and written by this one as they arrive, in episode order. Returns the dataset
    directory.
    """
    import minari

    _check_collect_args(actions, episodes, seed)
    workers = max(1, min(int(workers), episodes))
    task = get_task(task_name)
    expert = load_expert_for(expert_path, task)
    base, target = _prepare_target(dataset_id, root, overwrite)

    versions = _versions()
    command = _collect_command(expert_path, task_name, episodes, actions, seed, dataset_id, root)
    provenance = _Provenance(task, expert, expert_path, episodes, actions, seed, command, versions)
    create_kwargs: dict[str, Any] = dict(
        algorithm_name=f"expert rollout ({expert.variant}, actions={actions})",
        description=provenance.description(),
        requirements=[f"{p}=={versions[p]}" for p in REQUIRED_PACKAGES],
    )

    try:
        with _minari_datasets_path(base), quiet_minari():
            write = DatasetWriter(dataset_id, task, create_kwargs)
            if workers == 1:
                rollout_episodes(task, expert, range(episodes), actions, seed, write, progress)
            else:
                collect_in_workers(task, expert, episodes, actions, seed, write, workers, progress)
            write.finish()
            dataset = minari.load_dataset(dataset_id)
            dataset.storage.update_metadata(provenance.metadata())
    except BaseException:
        shutil.rmtree(target, ignore_errors=True)  # never leave a half-written dataset
        raise
    return str(target)


def collect_npz(
    expert_path: str,
    task_name: str,
    path: str | os.PathLike,
    *,
    episodes: int,
    actions: ActionMode,
    seed: int,
    workers: int = 1,
    progress: bool = True,
    overwrite: bool = False,
) -> str:
    """Like :func:`collect`, but write poil's npz format to ``path`` (small, one file): the
    Minari dataset is made in a temporary root and converted; ``source`` keeps its description
    with this command."""
    from dataclasses import replace

    from poil.data.loaders import load_minari, save_npz

    path = Path(path)
    if path.exists() and not overwrite:
        raise DataError(f"{path}: already exists; pass --overwrite (or another --out)")
    if path.is_dir():
        raise DataError(f"{path}: is a directory; --out expected a file ending in .npz")
    check_writable(path.parent, "--out")
    with tempfile.TemporaryDirectory() as tmp:
        directory = collect(
            expert_path,
            task_name,
            episodes=episodes,
            actions=actions,
            seed=seed,
            dataset_id="poil/collected-v0",
            root=tmp,
            workers=workers,
            progress=progress,
        )
        data = load_minari(directory)
        import minari

        with _minari_datasets_path(Path(tmp)), quiet_minari():
            description = minari.load_dataset("poil/collected-v0").storage.metadata["description"]
    command = " ".join(
        ["poil", "collect", "--expert", shlex.quote(str(expert_path)), "--task", task_name]
        + ["--episodes", str(episodes), "--actions", actions, "--seed", str(seed)]
        + ["--out", shlex.quote(str(path))]
    )
    description = description.split(" Command: ")[0] + f" Command: {command}. Versions: "
    description += ", ".join(f"{k} {v}" for k, v in _versions().items())
    try:
        save_npz(replace(data, source=description), path)
    except OSError as e:  # the rollouts are not lost: kept beside the temporary folder
        fd, kept = tempfile.mkstemp(prefix="poil-collect-", suffix=".npz")
        os.close(fd)
        save_npz(replace(data, source=description), kept)
        raise DataError(f"{path}: not written ({e.strerror}); the data is kept in {kept}") from e
    return str(path)
