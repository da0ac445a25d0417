"""Expert episodes rolled out for collection. Episode ``i`` always uses
``env.reset(seed=seed + i)`` and action noise from ``np.random.default_rng([seed, i])``, so the
data does not depend on how many environments a worker steps together, nor on the number of
workers. The cost is the simulator's: a worker steps ``ENVS_PER_WORKER`` environments with one
batched expert call per step, as one batch on its core where ``poil.envs.batch.batched`` has a
stepper for them (locomotion v5 and Adroit: the numbers ``env.step`` gives, infos included), and
records into preallocated arrays (``poil bench`` measures it against bare ``env.step`` on the
same episodes)."""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Callable, Iterator, Sequence
from typing import Any, Literal

import numpy as np

from poil.data.expert_policy import ExpertPolicy
from poil.envs import batch
from poil.envs.tasks import Task

SAMPLE_INFO_KEYS = ("action_mean", "action_log_std")

ActionMode = Literal["sample", "mean"]


@contextlib.contextmanager
def quiet_minari() -> Iterator[None]:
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

    def __init__(
        self, env, horizon: int, stepper: batch.BatchStepper | None = None, slot: int = 0
    ) -> None:
        """``stepper``: the batch stepper that steps ``env`` (its environment ``slot``)."""
        self.env = env
        self.horizon = max(1, horizon)
        self.index = -1
        self.stepper, self.slot = stepper, slot

    def start(self, index: int, seed: int, extra: dict[str, np.ndarray]) -> np.ndarray:
        """Reset for episode ``index``; returns its first observation."""
        self.index = index
        self.rng = np.random.default_rng([seed, index])
        if self.stepper is not None:
            obs, info = self.stepper.reset_one(self.slot, seed + index)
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
        """Record one step's outcome (from ``env.step`` or the stepper); True when the episode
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
    stepper = live[0].stepper
    if stepper is not None:  # live lanes are in slot order, as the stepper returns its rows
        active = np.zeros(len(stepper.envs), bool)
        active[[lane.slot for lane in live]] = True
        full = np.zeros((len(stepper.envs), *actions.shape[1:]), actions.dtype)
        full[active] = actions
        o, r, term, trunc, infos = stepper.step(full, active)
    for j, lane in enumerate(live):
        if stepper is not None:
            info = {k: v[j] for k, v in infos.items()}
            ended = lane.record(actions[j], gaussians, j, o[j], r[j], term[j], trunc[j], info)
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


def rollout_episodes(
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
    batched: bool = True,
) -> None:
    """Roll episodes ``indices`` out, ``envs`` at a time (default ``ENVS_PER_WORKER``), and hand
    them to ``write`` in the order of ``indices``, ``flush`` at a time (default
    ``FLUSH_EPISODES``; minari EpisodeBuffers).

    Every live environment is stepped once per round, with one batched expert call for all of
    them; an environment whose episode ended starts the next index. Episode ``i`` resets with
    ``seed + i`` and draws its noise from ``default_rng([seed, i])`` alone, so the data is the
    same whatever ``envs`` is (and whatever the split into workers). ``batched=False`` steps each
    environment through ``env.step`` even where a batch stepper could (the same data)."""
    order = [int(i) for i in indices]
    extra = (
        {k: np.zeros(expert.act_dim, np.float32) for k in SAMPLE_INFO_KEYS}
        if mode == "sample"
        else {}
    )
    count = max(1, min(envs or ENVS_PER_WORKER, len(order)))
    made = [task.make_env() for _ in range(count)]
    stepper = batch.batched(made, threads=1) if batched else None  # a worker: a core
    lanes = [_Lane(env, task.max_episode_steps, stepper, j) for j, env in enumerate(made)]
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
        if stepper is not None:
            stepper.close()
        for lane in lanes:
            lane.env.close()
