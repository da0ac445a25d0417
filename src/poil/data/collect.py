"""Make a Minari dataset by rolling an expert policy out in a task's environment.

Written with Minari's own API (``DataCollector(record_infos=True)`` + ``create_dataset``), so
``minari.load_dataset(dataset_id)`` reads it and :func:`poil.data.loaders.load_dataset` flattens
it. Episode ``i`` always uses ``env.reset(seed=seed + i)`` and action noise from
``np.random.default_rng([seed, i])``, so the data does not depend on the number of workers.
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import multiprocessing as mp
import os
import shlex
import shutil
import tempfile
import warnings
from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any, Literal

import numpy as np

from poil.data.dataset import DataError
from poil.data.experts import ExpertPolicy, load_expert
from poil.data.loaders import minari_root
from poil.tasks import Task, env_spaces, get_task
from poil.train.checkpoint import try_lock

ActionMode = Literal["sample", "mean"]
VERSIONED_PACKAGES = ("gymnasium", "gymnasium-robotics", "mujoco", "minari", "numpy", "poil")
# Pinned in the dataset's `requirements`, which minari checks in recover_environment().
REQUIRED_PACKAGES = ("gymnasium", "gymnasium-robotics", "mujoco")
SAMPLE_INFO_KEYS = ("action_mean", "action_log_std")


def _versions() -> dict[str, str]:
    out = {}
    for name in VERSIONED_PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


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


WORK_PREFIX = ".poil-collect-"
"""Hidden folders in a Minari root that hold one collection's temporary files (minari's
listing skips them)."""


@contextlib.contextmanager
def _work_folder(base: Path) -> Iterator[Path]:
    """A private folder in ``base`` for one collection's temporary files (minari's episode
    buffers, the workers' parts), removed afterwards. Its lock file, held while it lives, tells
    others that it is in use: folders whose lock is free were left by a collection that was
    killed, and are removed first."""
    for path in base.glob(WORK_PREFIX + "*"):
        lock_path = path if path.suffix == ".lock" else path.with_name(path.name + ".lock")
        if lock := try_lock(lock_path):  # free: its collection is gone
            shutil.rmtree(lock_path.with_suffix(""), ignore_errors=True)
            lock_path.unlink(missing_ok=True)
            lock.close()
    # The lock is held before the folder exists: a live collection's folder is never taken for
    # one left behind.
    fd, lock_path = tempfile.mkstemp(dir=base, prefix=WORK_PREFIX, suffix=".lock")
    os.close(fd)
    lock = try_lock(Path(lock_path))
    folder = Path(lock_path[: -len(".lock")])
    folder.mkdir()
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)
        Path(lock_path).unlink(missing_ok=True)
        lock.close()


@contextlib.contextmanager
def _quiet_minari() -> Iterator[None]:
    # minari warns for every optional metadata field left empty (author, email, permalink,
    # eval_env); the provenance that matters is in `description` and the "poil" metadata.
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r".*is set to None", category=UserWarning)
        yield


class _Pending:
    """The expert's Gaussian for the step about to be taken, handed to the step callback."""

    def __init__(self) -> None:
        self.infos: dict[str, np.ndarray] = {}


def _step_callback(pending: _Pending, extra: dict[str, np.ndarray]) -> type:
    """A minari StepDataCallback class recording infos with one fixed structure per episode.

    Minari requires every step's info to have the reset info's structure. We keep the env's
    reset-info keys (numeric only; a key missing at a step is recorded as zeros) plus ``extra``
    (zeros on the reset row, then the pending values). Keys that only appear after reset
    (e.g. Hopper's ``x_velocity``, Adroit's ``success``) are not recorded.
    """
    from minari import StepDataCallback

    class _Callback(StepDataCallback):
        def __init__(self) -> None:
            self.template: dict[str, np.ndarray] = {}

        def __call__(self, env, obs, info, action=None, rew=None, terminated=None, truncated=None):
            data = super().__call__(env, obs, info, action, rew, terminated, truncated)
            if action is None:  # reset
                self.template = {
                    k: np.zeros_like(np.asarray(v))
                    for k, v in info.items()
                    if np.asarray(v).dtype.kind in "biuf"
                }
                self.template.update(extra)
                data["info"] = {k: v.copy() for k, v in self.template.items()}
            else:
                values = {**info, **pending.infos}
                data["info"] = {
                    k: np.asarray(values.get(k, z), dtype=z.dtype).reshape(z.shape)
                    for k, z in self.template.items()
                }
            return data

    return _Callback


def _rollout(
    task: Task,
    expert: ExpertPolicy,
    indices: Sequence[int],
    mode: ActionMode,
    seed: int,
    progress: bool,
    position: int = 0,
):
    """Roll episodes ``indices`` out into a fresh minari DataCollector (the caller closes it)."""
    from minari import DataCollector
    from tqdm.auto import tqdm

    pending = _Pending()
    extra = (
        {k: np.zeros(expert.act_dim, np.float32) for k in SAMPLE_INFO_KEYS}
        if mode == "sample"
        else {}
    )
    env = DataCollector(
        task.make_env(), step_data_callback=_step_callback(pending, extra), record_infos=True
    )
    space = env.action_space
    bar = tqdm(
        indices,
        desc=f"collect {task.name}" + (f" [{position}]" if position else ""),
        unit="ep",
        disable=not progress,
        position=position,
        leave=position == 0,
    )
    try:
        for i in bar:
            i = int(i)
            obs, _ = env.reset(seed=seed + i)
            rng = np.random.default_rng([seed, i])
            done = False
            while not done:
                if mode == "sample":
                    a, mean, log_std = expert.sample_action(obs, rng)
                    pending.infos = {
                        "action_mean": mean.astype(np.float32),
                        "action_log_std": log_std.astype(np.float32),
                    }
                else:
                    a = expert.mean_action(obs)
                action = np.clip(a.astype(space.dtype), space.low, space.high)
                obs, _, terminated, truncated, _ = env.step(action)
                done = terminated or truncated
    except BaseException:
        env.close()
        raise
    finally:
        bar.close()
    return env


def _collect_part(
    expert_path: str,
    expert_sha256: str,
    task_name: str,
    indices: list[int],
    mode: ActionMode,
    seed: int,
    part_root: str,
    part_id: str,
    progress: bool,
    position: int,
) -> str:
    """Worker: roll ``indices`` out and write them as minari dataset ``part_id`` in ``part_root``.

    Returns the part's data directory.
    """
    expert = load_expert(expert_path)
    if expert.sha256 != expert_sha256:
        raise DataError(f"{expert_path}: expert file changed while collecting (sha256 differs)")
    with _minari_datasets_path(Path(part_root)), _quiet_minari():
        env = _rollout(get_task(task_name), expert, indices, mode, seed, progress, position)
        try:
            env.create_dataset(part_id, algorithm_name="poil collect part")
        finally:
            env.close()
    return str(Path(part_root) / part_id / "data")


def _check_dataset_id(dataset_id: str) -> None:
    from minari.dataset.minari_dataset import parse_dataset_id

    try:
        parse_dataset_id(dataset_id)
    except (ValueError, TypeError) as e:  # TypeError: minari's int(None) for a missing -vN
        raise DataError(
            f"{dataset_id}: dataset id: expected (namespace/)name-v<version>, e.g. "
            f"poil/hopper/expert-v0, got {dataset_id!r}"
        ) from e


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
    ``"mean"``: the deterministic action. With ``workers > 1`` episodes are split into contiguous
    chunks rolled out in spawned processes, each written as a part dataset; the parts are then
    appended in order into the final dataset and deleted. Returns the dataset directory.
    """
    import minari

    if actions not in ("sample", "mean"):
        raise DataError(f"collect: actions: expected 'sample' or 'mean', got {actions!r}")
    if episodes < 1:
        raise DataError(f"collect: episodes: expected >= 1, got {episodes}")
    if seed < 0:
        raise DataError(f"collect: seed: expected >= 0 (numpy and env seeds), got {seed}")
    workers = max(1, min(int(workers), episodes))
    task = get_task(task_name)
    expert = load_expert(expert_path)
    obs_dim, act_dim, _, _ = env_spaces(task)
    if (expert.obs_dim, expert.act_dim) != (obs_dim, act_dim):
        raise DataError(
            f"{expert_path}: expert dims: expected obs_dim {obs_dim} / act_dim {act_dim} for "
            f"task {task.name} ({task.env_id}), got obs_dim {expert.obs_dim} / act_dim "
            f"{expert.act_dim}"
        )
    _check_dataset_id(dataset_id)
    base = minari_root(root)
    target = base / dataset_id
    if target.exists():
        if not overwrite:
            raise DataError(
                f"{dataset_id}: dataset already exists at {target}; pass overwrite=True "
                "(or choose another id)"
            )
        shutil.rmtree(target)
    base.mkdir(parents=True, exist_ok=True)

    versions = _versions()
    command = " ".join(
        ["poil", "collect", "--expert", shlex.quote(str(expert_path)), "--task", task_name]
        + ["--episodes", str(episodes), "--actions", actions, "--seed", str(seed)]
        + ["--out", shlex.quote(dataset_id)]
        + (["--root", shlex.quote(str(root))] if root is not None else [])
    )
    how = (
        "actions sampled from the expert's Gaussian and clipped to the action bounds; "
        "infos/action_mean and infos/action_log_std hold the Gaussian"
        if actions == "sample"
        else "deterministic (mean) expert actions"
    )
    pen = ", ends when the pen drops (D4RL pen-v0)" if task.terminate_on_pen_drop else ""
    description = (
        f"{episodes} expert episodes of task {task.name} ({task.env_id}, max_episode_steps "
        f"{task.max_episode_steps}{pen}), expert {expert.variant} file {expert_path} "
        f"(sha256 {expert.sha256}), {how}. Episode i: env.reset(seed={seed} + i), noise "
        f"numpy.random.default_rng([{seed}, i]). Command: {command}. Versions: "
        + ", ".join(f"{k} {v}" for k, v in versions.items())
    )
    create_kwargs: dict[str, Any] = dict(
        algorithm_name=f"expert rollout ({expert.variant}, actions={actions})",
        description=description,
        requirements=[f"{p}=={versions[p]}" for p in REQUIRED_PACKAGES],
    )

    try:
        with _work_folder(base) as work, _minari_datasets_path(base), _quiet_minari():
            if workers == 1:
                with _minari_datasets_path(work):  # minari's buffers: in the work folder
                    env = _rollout(task, expert, range(episodes), actions, seed, progress)
                try:
                    env.create_dataset(dataset_id, **create_kwargs)
                finally:
                    env.close()
            else:
                _collect_parallel(
                    task,
                    expert,
                    episodes,
                    actions,
                    seed,
                    dataset_id,
                    work,
                    workers,
                    progress,
                    create_kwargs,
                )
            dataset = minari.load_dataset(dataset_id)
            extra: dict[str, Any] = {
                "poil": {
                    "expert_path": str(Path(expert_path).resolve()),
                    "expert_sha256": expert.sha256,
                    "expert_kind": expert.kind,
                    "expert_variant": expert.variant,
                    "task": task.name,
                    "env_id": task.env_id,
                    "max_episode_steps": task.max_episode_steps,
                    "terminate_on_pen_drop": task.terminate_on_pen_drop,
                    "actions": actions,
                    "seed": seed,
                    "episodes": episodes,
                    "command": command,
                    "versions": versions,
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
            dataset.storage.update_metadata(extra)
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
        raise DataError(f"{path}: already exists; pass overwrite=True (--overwrite)")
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

        with _minari_datasets_path(Path(tmp)), _quiet_minari():
            description = minari.load_dataset("poil/collected-v0").storage.metadata["description"]
    command = " ".join(
        ["poil", "collect", "--expert", shlex.quote(str(expert_path)), "--task", task_name]
        + ["--episodes", str(episodes), "--actions", actions, "--seed", str(seed)]
        + ["--out", shlex.quote(str(path))]
    )
    description = description.split(" Command: ")[0] + f" Command: {command}. Versions: "
    description += ", ".join(f"{k} {v}" for k, v in _versions().items())
    save_npz(replace(data, source=description), path)
    return str(path)


def _collect_parallel(
    task: Task,
    expert: ExpertPolicy,
    episodes: int,
    actions: ActionMode,
    seed: int,
    dataset_id: str,
    work: Path,
    workers: int,
    progress: bool,
    create_kwargs: dict[str, Any],
) -> None:
    """Parts in spawned workers (written in ``work``), then appended in episode order into
    ``dataset_id``."""
    import minari
    from minari.data_collector.callbacks import EpisodeMetadataCallback

    chunks = [c.tolist() for c in np.array_split(np.arange(episodes), workers)]
    jobs = [
        (
            expert.path,
            expert.sha256,
            task.name,
            chunk,
            actions,
            seed,
            str(work),
            f"part{k}-v0",
            progress,
            k,
        )
        for k, chunk in enumerate(chunks)
    ]
    # spawn, not fork: the parent may already hold jax / MuJoCo threads. An executor, not
    # mp.Pool: a worker that dies makes it raise (BrokenProcessPool) instead of hanging.
    ctx = mp.get_context("spawn")
    try:
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            futures = [pool.submit(_collect_part, *job) for job in jobs]
            part_paths = [f.result() for f in futures]
    except BrokenProcessPool as e:
        raise RuntimeError(
            "collect: a worker process died. Spawned workers re-import the main module: a "
            "script that calls collect(workers>1) must do so under "
            "`if __name__ == '__main__':`"
        ) from e
    env = task.make_env()
    try:
        final = minari.create_dataset_from_buffers(dataset_id, [], env=env, **create_kwargs)
    finally:
        env.close()
    for path in part_paths:
        final.storage.update_from_storage(minari.MinariDataset(path).storage)
    # update_from_storage drops the per-episode attrs; restore what DataCollector writes
    # (its reward statistics and the reset seed) so the result matches workers=1.
    storage = final.storage
    callback = EpisodeMetadataCallback()
    metadata = [
        {**callback(ep), "seed": seed + i}
        for i, ep in enumerate(storage.get_episodes(range(storage.total_episodes)))
    ]
    storage.update_episode_metadata(metadata)
