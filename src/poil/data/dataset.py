"""The in-memory expert dataset: validated flat transition arrays plus episode boundaries.

Every loader builds an :class:`ExpertDataset`; its constructor runs :func:`validate_arrays`, so
shapes, dtypes, NaN/inf and episode structure are checked once, in one place, whatever the
file format. Terminations (the MDP ended: do not bootstrap) and truncations (the episode was cut
off: bootstrap from ``next_observations``) are kept apart.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from poil.envs.tasks import Task

ACTION_BOUND_TOL = 1e-6  # float32 rounding of a clipped action may sit just outside the bound


class DataError(ValueError):
    """Bad input data. The message names the source, the field, what was expected and found."""


def _fail(source: str, name: str, expected: str, got: str) -> DataError:
    return DataError(f"{source}: field {name!r}: expected {expected}, got {got}")


def _numeric(source: str, name: str, x: object, expected: str) -> np.ndarray:
    """``x`` as an array of numbers (bool, int or float), or a DataError naming the field."""
    arr = np.asarray(x)
    if arr.dtype.kind not in "biuf":
        raise _fail(source, name, expected, f"dtype {arr.dtype}")
    return arr


def _floating(source: str, name: str, x: object, expected: str) -> np.ndarray:
    """``x`` as a floating-point array: integer states or actions are refused, not cast (an
    integer action is usually a discrete action id, which no policy here can imitate)."""
    arr = np.asarray(x)
    if arr.dtype.kind != "f":
        raise _fail(source, name, expected, f"dtype {arr.dtype}")
    return arr


def _first_bad_row(bad: np.ndarray) -> int:
    rows = bad.reshape(bad.shape[0], -1).any(axis=1) if bad.ndim > 1 else bad
    return int(np.flatnonzero(rows)[0])


def _check_finite(source: str, name: str, arr: np.ndarray) -> None:
    bad = ~np.isfinite(arr)
    if bad.any():
        row = _first_bad_row(bad)
        what = "NaN" if np.isnan(arr[row]).any() else "inf"
        raise _fail(source, name, "finite values", f"{what} in row {row}")


def _flags(source: str, name: str, x: object, n: int) -> np.ndarray:
    arr = _numeric(source, name, x, f"shape ({n},) bool")
    if arr.shape != (n,):
        raise _fail(source, name, f"shape ({n},) bool", f"shape {arr.shape}")
    if arr.dtype.kind != "b":
        # D4RL files store flags as float or int 0/1; anything else is not a flag.
        ok = (arr == 0) | (arr == 1)
        if not ok.all():
            row = int(np.flatnonzero(~ok)[0])
            raise _fail(source, name, "0/1 flags", f"{arr[row]!r} in row {row}")
    return arr.astype(bool)


def _check_transitions(
    source: str,
    observations: object,
    actions: object,
    next_observations: object,
    rewards: object,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Observations, actions, next observations and rewards as arrays, their dtypes, shapes and
    values (finite) checked."""
    obs = _floating(source, "observations", observations, "shape (N, obs_dim) float")
    if obs.ndim != 2 or obs.shape[0] == 0 or obs.shape[1] == 0:
        raise _fail(source, "observations", "shape (N, obs_dim) float, N >= 1", f"{obs.shape}")
    n = obs.shape[0]
    act = _floating(source, "actions", actions, f"shape ({n}, act_dim) float")
    if act.ndim != 2 or act.shape[0] != n or act.shape[1] == 0:
        raise _fail(source, "actions", f"shape ({n}, act_dim) float", f"{act.shape}")
    nxt = _floating(source, "next_observations", next_observations, f"shape {obs.shape} float")
    if nxt.shape != obs.shape:
        raise _fail(source, "next_observations", f"shape {obs.shape} float", f"{nxt.shape}")
    rew = _numeric(source, "rewards", rewards, f"shape ({n},) float")
    if rew.shape != (n,):
        raise _fail(source, "rewards", f"shape ({n},) float", f"{rew.shape}")
    for name, arr in (
        ("observations", obs),
        ("actions", act),
        ("next_observations", nxt),
        ("rewards", rew),
    ):
        _check_finite(source, name, arr)
    return obs, act, nxt, rew


def _check_episode_starts(source: str, episode_starts: object, n: int) -> np.ndarray:
    """The episode starts as int64, checked: strictly increasing from 0, all below ``n``."""
    starts = _numeric(source, "episode_starts", episode_starts, "shape (E,) int")
    if starts.ndim != 1 or starts.size == 0 or starts.dtype.kind not in "iu":
        raise _fail(
            source, "episode_starts", "shape (E,) int, E >= 1", f"{starts.shape} {starts.dtype}"
        )
    starts = starts.astype(np.int64)
    if starts[0] != 0 or (np.diff(starts) <= 0).any() or starts[-1] >= n:
        raise _fail(
            source,
            "episode_starts",
            f"strictly increasing indices starting at 0 and below N={n}",
            f"{starts[:5].tolist()}{'...' if starts.size > 5 else ''} (E={starts.size})",
        )
    return starts


def _check_episode_boundaries(
    source: str, starts: np.ndarray, n: int, term: np.ndarray, trunc: np.ndarray
) -> None:
    """Refuse a termination or truncation flag anywhere but on an episode's last transition."""
    # An episode may only end (terminate or be truncated) on its last transition; a flag inside
    # an episode means the boundaries and the flags disagree.
    last = np.zeros(n, dtype=bool)
    last[np.append(starts[1:] - 1, n - 1)] = True
    for name, flag in (("terminations", term), ("truncations", trunc)):
        inside = flag & ~last
        if inside.any():
            row = int(np.flatnonzero(inside)[0])
            ep = int(np.searchsorted(starts, row, side="right") - 1)
            raise _fail(
                source,
                name,
                "True only on the last transition of an episode",
                f"True in row {row}, inside episode {ep} (rows {starts[ep]}..)",
            )


def _check_infos(source: str, infos: dict[str, object] | None, n: int) -> dict[str, np.ndarray]:
    """The infos as numeric arrays, one row per transition."""
    out: dict[str, np.ndarray] = {}
    for key, value in (infos or {}).items():
        name = f"infos/{key}"
        arr = _numeric(source, name, value, f"shape ({n}, ...) numeric")
        if arr.ndim == 0 or arr.shape[0] != n:
            raise _fail(source, name, f"shape ({n}, ...) numeric", f"{arr.shape}")
        out[key] = arr
    return out


def validate_arrays(
    source: str,
    observations: object,
    actions: object,
    next_observations: object,
    rewards: object,
    terminations: object,
    truncations: object,
    episode_starts: object,
    infos: dict[str, object] | None = None,
) -> dict[str, object]:
    """Check and convert the raw arrays of a dataset; return them in their canonical dtypes.

    Observations, actions, next observations and rewards become float32, flags bool, episode
    starts int64. Raises :class:`DataError` for a wrong dtype or shape, NaN/inf (naming the first
    bad row), malformed episode starts, or a termination/truncation flag inside an episode.
    """
    obs, act, nxt, rew = _check_transitions(
        source, observations, actions, next_observations, rewards
    )
    n = obs.shape[0]
    term = _flags(source, "terminations", terminations, n)
    trunc = _flags(source, "truncations", truncations, n)
    starts = _check_episode_starts(source, episode_starts, n)
    _check_episode_boundaries(source, starts, n, term, trunc)
    out_infos = _check_infos(source, infos, n)
    return dict(
        observations=obs.astype(np.float32, copy=False),
        actions=act.astype(np.float32, copy=False),
        next_observations=nxt.astype(np.float32, copy=False),
        rewards=rew.astype(np.float32, copy=False),
        terminations=term,
        truncations=trunc,
        episode_starts=starts,
        infos=out_infos,
    )


ARRAY_FIELDS = (
    "observations",
    "actions",
    "next_observations",
    "rewards",
    "terminations",
    "truncations",
    "episode_starts",
)
"""The arrays an ``ExpertDataset`` is made of and training reads, in the order its digest and
poil's .npz files take them."""
_ROW_FIELDS = ARRAY_FIELDS[:-1]
"""Those with one row per transition."""


@dataclass(frozen=True, eq=False)
class ExpertDataset:
    """Flat expert transitions with episode boundaries.

    Episode ``e`` is rows ``[episode_starts[e], episode_starts[e+1])``; the last one ends at N.
    Arrays are converted to canonical dtypes and validated on construction (see
    :func:`validate_arrays`).
    """

    observations: np.ndarray  # (N, obs_dim) float32
    actions: np.ndarray  # (N, act_dim) float32
    next_observations: np.ndarray  # (N, obs_dim) float32
    rewards: np.ndarray  # (N,) float32
    terminations: np.ndarray  # (N,) bool
    truncations: np.ndarray  # (N,) bool
    episode_starts: np.ndarray  # (E,) int64
    source: str
    infos: dict[str, np.ndarray] = field(default_factory=dict)  # per-transition, leading dim N
    selection: str = "all"

    def __post_init__(self) -> None:
        checked = validate_arrays(
            self.source,
            self.observations,
            self.actions,
            self.next_observations,
            self.rewards,
            self.terminations,
            self.truncations,
            self.episode_starts,
            self.infos,
        )
        for name, value in checked.items():
            object.__setattr__(self, name, value)

    @property
    def num_transitions(self) -> int:
        """N, the number of transitions."""
        return int(self.observations.shape[0])

    @property
    def num_episodes(self) -> int:
        """E, the number of episodes."""
        return int(self.episode_starts.shape[0])

    @property
    def obs_dim(self) -> int:
        """Size of one observation."""
        return int(self.observations.shape[1])

    @property
    def act_dim(self) -> int:
        """Size of one action."""
        return int(self.actions.shape[1])

    @property
    def episode_lengths(self) -> np.ndarray:
        """(E,) int64 number of transitions in each episode."""
        return np.diff(np.append(self.episode_starts, self.num_transitions))

    def digest(self) -> str:
        """sha256 of the arrays training reads (their canonical dtypes, in order): the data's
        identity by content, whatever file or format it came from."""
        h = hashlib.sha256()
        for name in ARRAY_FIELDS:
            arr = np.ascontiguousarray(getattr(self, name))
            h.update(f"{name}{arr.dtype.str}{arr.shape}".encode())
            h.update(arr.tobytes())
        return h.hexdigest()

    def episode_returns(self) -> np.ndarray:
        """(E,) float64 undiscounted sum of rewards of each episode."""
        return np.add.reduceat(self.rewards.astype(np.float64), self.episode_starts)

    def _some_episodes(self, indices: list[int]) -> ExpertDataset:
        """Episodes ``indices`` (0-based) as a new dataset, in that order."""
        e = self.num_episodes
        bad = [i for i in indices if not 0 <= i < e]
        if not indices or bad:
            raise DataError(
                f"{self.source}: selection: expected episodes=[...] of indices in 0..{e - 1} "
                f"(0-based; the dataset has {e} episodes), got {indices}"
            )
        ends = np.append(self.episode_starts[1:], self.num_transitions)
        rows = np.concatenate([np.arange(self.episode_starts[i], ends[i]) for i in indices])
        lengths = ends[indices] - self.episode_starts[indices]
        label = "episodes=" + ",".join(map(str, indices))
        return dataclasses.replace(
            self,
            **{name: getattr(self, name)[rows] for name in _ROW_FIELDS},
            episode_starts=np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64),
            infos={k: v[rows] for k, v in self.infos.items()},
            selection=label if self.selection == "all" else f"{self.selection},{label}",
        )

    def __repr__(self) -> str:
        returns = self.episode_returns()
        shown = f"{returns.mean():.1f} ± {returns.std():.1f}" if len(returns) else "-"
        return (
            f"ExpertDataset({self.source}"
            + ("" if self.selection == "all" else f" [{self.selection}]")
            + f": {self.num_episodes} episode(s), {self.num_transitions} transitions, obs_dim "
            f"{self.obs_dim}, act_dim {self.act_dim}, episode return {shown})"
        )

    def _episodes(self, first: int, stop: int, selection: str) -> ExpertDataset:
        """Episodes ``first .. stop-1`` (0-based) as a new dataset."""
        lo = int(self.episode_starts[first])
        hi = int(self.episode_starts[stop]) if stop < self.num_episodes else self.num_transitions
        rows = slice(lo, hi)
        return dataclasses.replace(
            self,
            observations=self.observations[rows],
            actions=self.actions[rows],
            next_observations=self.next_observations[rows],
            rewards=self.rewards[rows],
            terminations=self.terminations[rows],
            truncations=self.truncations[rows],
            episode_starts=self.episode_starts[first:stop] - lo,
            infos={k: v[rows] for k, v in self.infos.items()},
            selection=selection if self.selection == "all" else f"{self.selection},{selection}",
        )

    def select(
        self,
        *,
        traj: int | None = None,
        demos: int | None = None,
        episodes: Sequence[int] | None = None,
    ) -> ExpertDataset:
        """A subset of episodes: ``traj=K`` keeps only episode K (1-based, the paper's trajK);
        ``demos=N`` keeps the first N episodes; ``episodes=[i, j, ...]`` keeps those (0-based
        indices, in the order given). None: ``self``. More than one, or out of range: DataError.
        """
        given = {"traj": traj, "demos": demos, "episodes": episodes}
        chosen = {k: v for k, v in given.items() if v is not None}
        if len(chosen) > 1:
            raise DataError(
                f"{self.source}: selection: expected at most one of traj=, demos= and "
                f"episodes=, got {', '.join(f'{k}={v}' for k, v in chosen.items())}"
            )
        e = self.num_episodes
        if episodes is not None:
            return self._some_episodes([int(i) for i in episodes])
        if traj is not None:
            if not 1 <= traj <= e:
                raise DataError(
                    f"{self.source}: selection: expected traj in 1..{e} (1-based; the dataset "
                    f"has {e} episodes), got traj={traj}"
                )
            return self._episodes(traj - 1, traj, f"traj={traj}")
        if demos is not None:
            if not 1 <= demos <= e:
                raise DataError(
                    f"{self.source}: selection: expected demos in 1..{e} (the dataset has {e} "
                    f"episodes), got demos={demos}"
                )
            return self._episodes(0, demos, f"demos={demos}")
        return self

    def validate_for(self, task: Task) -> None:
        """Check observation size, action size and action bounds against ``task``'s environment."""
        from poil.envs.tasks import env_spaces

        obs_dim, act_dim, low, high = env_spaces(task)
        where = f"task {task.name} ({task.env_id})"
        if self.obs_dim != obs_dim:
            raise _fail(
                self.source,
                "observations",
                f"obs_dim {obs_dim} for {where}",
                f"obs_dim {self.obs_dim}",
            )
        if self.act_dim != act_dim:
            raise _fail(
                self.source, "actions", f"act_dim {act_dim} for {where}", f"act_dim {self.act_dim}"
            )
        out = (self.actions < low - ACTION_BOUND_TOL) | (self.actions > high + ACTION_BOUND_TOL)
        if out.any():
            row, col = (int(i) for i in np.argwhere(out)[0])
            raise _fail(
                self.source,
                "actions",
                f"values within the action bounds of {where} "
                f"[{float(low[col]):g}, {float(high[col]):g}] (tolerance {ACTION_BOUND_TOL:g})",
                f"{float(self.actions[row, col]):g} at row {row}, column {col} "
                f"({int(out.any(axis=1).sum())} rows out of bounds)",
            )

    def obs_stats(self, eps: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
        """(mean, std + eps) of the observations, float32; computed in float64 for accuracy."""
        obs = self.observations.astype(np.float64)
        return obs.mean(axis=0).astype(np.float32), (obs.std(axis=0) + eps).astype(np.float32)
