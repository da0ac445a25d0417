"""Make a Minari dataset by rolling an expert policy out in a task's environment.

Written with Minari's own API (``create_dataset_from_buffers``, with the arrays, infos and episode
attrs its ``DataCollector(record_infos=True)`` records), so ``minari.load_dataset(dataset_id)``
reads it and :func:`poil.data.loaders.load_dataset` flattens it. Episode ``i`` always uses
``env.reset(seed=seed + i)`` and action noise from ``np.random.default_rng([seed, i])``, so the
data does not depend on how many environments a worker steps together, nor on the number of
workers. The cost is the simulator's: a worker steps ``ENVS_PER_WORKER`` environments with one
batched expert call per step and records into preallocated arrays (``poil bench`` measures it
against bare ``env.step`` on the same episodes).
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import json
import multiprocessing as mp
import os
import shlex
import shutil
import tempfile
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from poil.adroit_batch import AdroitBatch, adroit_kind
from poil.data.dataset import DataError
from poil.data.experts import ExpertPolicy, load_expert_for
from poil.data.loaders import minari_root
from poil.io import check_writable, file_sha256
from poil.tasks import Task, get_task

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


@contextlib.contextmanager
def _quiet_minari() -> Iterator[None]:
    # minari warns for every optional metadata field left empty (author, email, permalink,
    # eval_env); the provenance that matters is in `description` and the "poil" metadata.
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r".*is set to None", category=UserWarning)
        yield


ENVS_PER_WORKER = 8
"""Episodes a worker steps together: one expert call per step for all of them (door: 59 us for
8 rows against 38 for one). Interleaved, they step about 2% slower than one environment, and
each costs its making (about 30 ms for door), which a long collection amortises
(``benchmarks/collect_overhead.py``)."""
FLUSH_EPISODES = 256
"""Finished episodes held in memory before they are written (in episode order)."""


class _Lane:
    """One environment and the episode it is in, recorded into preallocated arrays: what
    minari's DataCollector would record (observations from the reset on, actions, rewards,
    terminations, truncations, infos)."""

    def __init__(self, env, horizon: int, batch: AdroitBatch | None = None, slot: int = 0) -> None:
        """``batch``: the :class:`AdroitBatch` that steps ``env`` (its environment ``slot``)."""
        self.env = env
        self.horizon = max(1, horizon)
        self.index = -1
        self.batch, self.slot = batch, slot

    def start(self, index: int, seed: int, extra: dict[str, np.ndarray]) -> np.ndarray:
        """Reset for episode ``index``; returns its first observation."""
        self.index = index
        self.rng = np.random.default_rng([seed, index])
        if self.batch is not None:
            obs, info = self.batch.reset_one(self.slot, seed + index)
        else:
            obs, info = self.env.reset(seed=seed + index)
        # The info structure of the whole episode: the reset info's numeric keys, then the
        # expert's Gaussian when sampling; zeros on the reset row (as poil's callback wrote).
        template = {
            k: np.zeros_like(np.asarray(v))
            for k, v in info.items()
            if np.asarray(v).dtype.kind in "biuf"
        }
        template.update(extra)
        self.env_keys = [(k, z.dtype, z.shape) for k, z in template.items() if k not in extra]
        rows = self.horizon + 1
        obs = np.asarray(obs)
        self.observations = np.empty((rows, *obs.shape), obs.dtype)
        self.observations[0] = obs
        space = self.env.action_space
        self.actions = np.empty((rows - 1, *space.shape), space.dtype)
        self.rewards: list[Any] = []
        self.terminations: list[bool] = []
        self.truncations: list[bool] = []
        self.infos = {k: np.zeros((rows, *z.shape), z.dtype) for k, z in template.items()}
        self.t = 0
        return obs

    def _grow(self) -> None:
        """Double the arrays (an episode longer than the task's time limit: a bare gym id)."""
        self.horizon *= 2

        def grown(a: np.ndarray, rows: int) -> np.ndarray:
            out = np.zeros((rows, *a.shape[1:]), a.dtype)
            out[: len(a)] = a
            return out

        self.observations = grown(self.observations, self.horizon + 1)
        self.actions = grown(self.actions, self.horizon)
        self.infos = {k: grown(v, self.horizon + 1) for k, v in self.infos.items()}

    def step(self, action: np.ndarray, gaussians: dict[str, np.ndarray], row: int) -> bool:
        """One ``env.step`` (the new observation in ``self.obs``), recording row ``row`` of
        each of ``gaussians``; True when the episode ended."""
        return self.record(action, gaussians, row, *self.env.step(action))

    def record(
        self,
        action: np.ndarray,
        gaussians: dict[str, np.ndarray],
        row: int,
        obs: np.ndarray,
        reward: Any,
        terminated: bool,
        truncated: bool,
        info: dict[str, Any],
    ) -> bool:
        """Record one step's outcome (from ``env.step`` or the batch); True when the episode
        ended."""
        if self.t == self.horizon:
            self._grow()
        t = self.t = self.t + 1
        for k, dtype, shape in self.env_keys:
            if k in info:
                self.infos[k][t] = np.asarray(info[k], dtype=dtype).reshape(shape)
        for k, v in gaussians.items():
            self.infos[k][t] = v[row]
        self.obs = obs
        self.observations[t] = obs
        self.actions[t - 1] = action
        self.rewards.append(reward)
        self.terminations.append(bool(terminated))
        self.truncations.append(bool(truncated))
        return bool(terminated or truncated)

    def buffer(self, seed: int):
        from minari.data_collector import EpisodeBuffer

        t = self.t
        return EpisodeBuffer(
            seed=seed + self.index,
            observations=self.observations[: t + 1],
            actions=self.actions[:t],
            rewards=np.asarray(self.rewards),
            terminations=np.asarray(self.terminations),
            truncations=np.asarray(self.truncations),
            infos={k: v[: t + 1] for k, v in self.infos.items()},
        )


def _progress_bar(task_name: str, total: int, progress: bool, position: int) -> Any:
    """The tqdm bar of one rollout: a worker's (``position`` > 0) is labelled and not left."""
    from tqdm.auto import tqdm

    return tqdm(
        total=total,
        desc=f"collect {task_name}" + (f" [{position}]" if position else ""),
        unit="ep",
        disable=not progress,
        position=position,
        leave=position == 0,
    )


def _start_lanes(
    lanes: list[_Lane],
    todo: Iterator[int],
    obs: np.ndarray,
    seed: int,
    extra: dict[str, np.ndarray],
) -> list[_Lane]:
    """Start the first episodes of ``todo``, one per lane; returns the lanes that got one (their
    first observations in the rows of ``obs``)."""
    live: list[_Lane] = []
    for lane in lanes:
        if (i := next(todo, None)) is not None:
            obs[len(live)] = lane.start(i, seed, extra)
            live.append(lane)
    return live


def _expert_actions(
    expert: ExpertPolicy,
    mode: ActionMode,
    obs: np.ndarray,
    live: list[_Lane],
    noise: np.ndarray,
    space: Any,
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """One batched expert call for the live lanes (``obs``, a row each): their clipped actions
    and, when sampling, the Gaussians to record, a row per lane (none for ``"mean"``)."""
    n = len(live)
    gaussians: dict[str, np.ndarray] = {}
    if mode == "sample":
        pre, log_std = expert.gaussian(obs)
        for j, lane in enumerate(live):
            lane.rng.standard_normal(out=noise[j])
        actions = expert.to_action(pre + np.exp(log_std) * noise[:n])
        means = expert.to_action(pre) if expert.squash else pre
        gaussians = {
            "action_mean": means.astype(np.float32),
            "action_log_std": log_std.astype(np.float32),
        }
    else:
        actions = expert.mean_action(obs)
    # np.clip's values (NaN included) at a third of its cost per call on one row.
    return np.minimum(np.maximum(actions.astype(space.dtype), space.low), space.high), gaussians


def _step_lanes(
    live: list[_Lane],
    actions: np.ndarray,
    gaussians: dict[str, np.ndarray],
    obs: np.ndarray,
    todo: Iterator[int],
    done: dict[int, Any],
    seed: int,
    extra: dict[str, np.ndarray],
    bar: Any,
) -> list[_Lane]:
    """Step each live lane once; a finished episode goes to ``done`` and its lane starts the next
    index of ``todo``. Returns the lanes still live, their observations in the rows of ``obs``."""
    still: list[_Lane] = []
    batch = live[0].batch
    if batch is not None:  # live lanes are in slot order, as the batch returns its rows
        active = np.zeros(len(batch.envs), bool)
        active[[lane.slot for lane in live]] = True
        full = np.zeros((len(batch.envs), *actions.shape[1:]), actions.dtype)
        full[active] = actions
        outcome = batch.step(full, active)
    for j, lane in enumerate(live):
        if batch is not None:
            o, r, term, trunc = (part[j] for part in outcome)
            ended = lane.record(actions[j], gaussians, j, o, r, bool(term), bool(trunc), {})
        else:
            ended = lane.step(actions[j], gaussians, j)
        if not ended:
            obs[len(still)] = lane.obs
            still.append(lane)
            continue
        done[lane.index] = lane.buffer(seed)
        bar.update(1)
        if (i := next(todo, None)) is not None:
            obs[len(still)] = lane.start(i, seed, extra)
            still.append(lane)
    return still


def _release_in_order(
    order: list[int], next_out: int, done: dict[int, Any], ready: list[Any]
) -> int:
    """Move the finished episodes of ``done`` that follow the last released one onto ``ready``,
    in episode order; returns the position in ``order`` of the next one to release."""
    while next_out < len(order) and order[next_out] in done:
        ready.append(done.pop(order[next_out]))
        next_out += 1
    return next_out


def _rollout(
    task: Task,
    expert: ExpertPolicy,
    indices: Sequence[int],
    mode: ActionMode,
    seed: int,
    write: Callable[[list[Any]], None],
    progress: bool,
    position: int = 0,
    envs: int | None = None,
    flush: int | None = None,
) -> None:
    """Roll episodes ``indices`` out, ``envs`` at a time (default ``ENVS_PER_WORKER``), and hand
    them to ``write`` in the order of ``indices``, ``flush`` at a time (default
    ``FLUSH_EPISODES``; minari EpisodeBuffers).

    Every live environment is stepped once per round, with one batched expert call for all of
    them; an environment whose episode ended starts the next index. Episode ``i`` resets with
    ``seed + i`` and draws its noise from ``default_rng([seed, i])`` alone, so the data is the
    same whatever ``envs`` is (and whatever the split into workers)."""
    order = [int(i) for i in indices]
    extra = (
        {k: np.zeros(expert.act_dim, np.float32) for k in SAMPLE_INFO_KEYS}
        if mode == "sample"
        else {}
    )
    count = max(1, min(envs or ENVS_PER_WORKER, len(order)))
    made = [task.make_env() for _ in range(count)]
    # Adroit: stepped as one batch, the same numbers as env.step (poil.adroit_batch).
    batch = AdroitBatch(made, threads=1) if adroit_kind(made[0]) else None  # a worker: a core
    lanes = [_Lane(env, task.max_episode_steps, batch, j) for j, env in enumerate(made)]
    space = lanes[0].env.action_space
    obs = np.zeros((count, expert.obs_dim))  # each live lane's current observation, a row
    noise = np.zeros((count, expert.act_dim))
    bar = _progress_bar(task.name, len(order), progress, position)
    todo = iter(order)
    done: dict[int, Any] = {}  # finished, waiting for the episodes before them
    ready: list[Any] = []  # in episode order, not yet written
    next_out = 0
    try:
        live = _start_lanes(lanes, todo, obs, seed, extra)
        while live:
            actions, gaussians = _expert_actions(expert, mode, obs[: len(live)], live, noise, space)
            live = _step_lanes(live, actions, gaussians, obs, todo, done, seed, extra, bar)
            next_out = _release_in_order(order, next_out, done, ready)
            if len(ready) >= (flush or FLUSH_EPISODES) or (ready and next_out == len(order)):
                write(ready)
                ready = []
    finally:
        bar.close()
        for lane in lanes:
            lane.env.close()


class _Writer:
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


WORKER_BATCH = 16
"""Episodes a collection worker sends the writer at a time."""


def _collect_part(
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
        with _quiet_minari():
            _rollout(task, expert, indices, mode, seed, send, progress, position,
                     flush=WORKER_BATCH)  # fmt: skip
        queue.put(("done", position))
    except BaseException:
        queue.put(("error", traceback.format_exc()))
        raise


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
    return (meta is not None and "poil" in meta
            and (episodes is None or meta.get("total_episodes") == episodes))  # fmt: skip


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
                f"{dataset_id}: dataset already exists at {target}; pass overwrite=True "
                "(or choose another id)"
            )
        shutil.rmtree(target)  # replaced, or a collection a kill cut off (never finished)
    check_writable(base, "--root")  # before the rollouts, not after them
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
        + (["--root", shlex.quote(str(root))] if root is not None else [])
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
        with _minari_datasets_path(base), _quiet_minari():
            write = _Writer(dataset_id, task, create_kwargs)
            if workers == 1:
                _rollout(task, expert, range(episodes), actions, seed, write, progress)
            else:
                _collect_parallel(task, expert, episodes, actions, seed, write, workers, progress)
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
        raise DataError(f"{path}: already exists; pass overwrite=True (--overwrite)")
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

        with _minari_datasets_path(Path(tmp)), _quiet_minari():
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


def _collect_parallel(
    task: Task,
    expert: ExpertPolicy,
    episodes: int,
    actions: ActionMode,
    seed: int,
    write: _Writer,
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
            target=_collect_part,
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
        )  # fmt: skip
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
            if len(ready) >= FLUSH_EPISODES or (ready and next_index == episodes):
                write(ready)
                ready = []
    finally:
        for proc in procs:
            if proc.is_alive():
                proc.terminate()
            proc.join()
