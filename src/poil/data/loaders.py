"""Readers for expert data: Minari datasets (local root only), D4RL-layout HDF5 files and poil's
own ``.npz``. Each returns a validated :class:`~poil.data.dataset.ExpertDataset`.

Nothing is ever downloaded: a Minari id that is not in the local root is an error that says how
to get it.
"""

from __future__ import annotations

import io
import json
import os
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from poil.data.dataset import ARRAY_FIELDS, DataError, ExpertDataset, _flags

NPZ_FORMAT = "poil-dataset/1"
_FILE_SUFFIXES = {".npz", ".hdf5", ".h5"}
_D4RL_REQUIRED = ("observations", "actions", "rewards", "terminals", "timeouts")


def minari_root(root: str | os.PathLike | None = None) -> Path:
    """The local Minari datasets folder: ``root``, else ``$MINARI_DATASETS_PATH``, else
    ``~/.minari/datasets`` (the same rule minari itself follows)."""
    if root is not None:
        return Path(root).expanduser()
    env = os.environ.get("MINARI_DATASETS_PATH")
    if env:
        return Path(env).expanduser()
    return Path.home() / ".minari" / "datasets"


def load_dataset(spec: str, *, root: str | None = None) -> ExpertDataset:
    """Load expert data from ``spec``.

    * an existing ``*.npz``: poil's own format (:func:`load_npz`);
    * an existing ``*.hdf5`` / ``*.h5``: the D4RL layout (:func:`load_d4rl_hdf5`);
    * an existing directory holding ``data/``: a Minari dataset, read by path;
    * ``embedded:NAME``: a demonstration set shipped with poil (see :mod:`poil.embedded`);
    * anything else: a Minari dataset id, looked up in the local root (see :func:`minari_root`).
    """
    from poil.embedded import resolve

    spec = resolve(spec, "demos")
    path = Path(spec).expanduser()
    suffix = path.suffix.lower()
    if path.is_file():
        if suffix == ".npz":
            return load_npz(path)
        if suffix in (".hdf5", ".h5"):
            return load_d4rl_hdf5(path)
        raise DataError(
            f"{spec}: file type: expected a .npz (poil), .hdf5/.h5 (D4RL layout) file or a "
            f"Minari dataset directory, got a {suffix or 'suffix-less'} file"
        )
    if path.is_dir():
        if (path / "data").is_dir():
            return load_minari(path)
        raise DataError(
            f"{spec}: directory: expected a Minari dataset directory holding data/, "
            f"got a directory without data/"
        )
    if suffix in _FILE_SUFFIXES or spec.startswith(("/", "./", "../", "~")):
        raise DataError(f"{spec}: file not found")
    return load_minari(spec, root=root)


# ----------------------------------------------------------------------------------- Minari


REMOTE_NAMESPACES = ("D4RL", "mujoco", "minigrid", "atari", "metaworld")
"""Namespaces of Minari's remote datasets (``minari list remote``): only an id in one of them can
come from ``minari download``; an id of another namespace is one poil (or its user) made."""


def local_dataset_ids(root: Path) -> list[str]:
    """The ids of the Minari datasets under ``root`` (each a folder holding ``data/``)."""
    if not root.is_dir():
        return []
    return sorted(str(d.parent.relative_to(root)) for d in root.glob("**/data") if d.is_dir())


def _not_local(dataset_id: str, root: Path) -> DataError:
    present = local_dataset_ids(root)
    shown = ", ".join(present[:8]) + (f" and {len(present) - 8} more" if len(present) > 8 else "")
    found = f"it holds {shown}" if present else "it holds none"
    if dataset_id.split("/", 1)[0] in REMOTE_NAMESPACES:
        get = (
            f"`minari download {dataset_id}` on a machine with internet, then copy the folder "
            f"{dataset_id}/ into {root}"
        )
    else:
        get = f"`poil collect --expert FILE.npz --task TASK --out {dataset_id}` makes it"
    return DataError(
        f"{dataset_id}: Minari dataset not in {root} ({found}; the root is --data-root DIR, "
        f"else MINARI_DATASETS_PATH=DIR, else ~/.minari/datasets). Nothing is downloaded: {get}."
    )


def _flatten_infos(infos: dict | None, prefix: str = "") -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for key, value in (infos or {}).items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flatten_infos(value, f"{name}/"))
        else:
            out[name] = np.asarray(value)
    return out


def _step_infos(infos: dict[str, np.ndarray], t: int) -> dict[str, np.ndarray]:
    """The per-step infos of a T-step episode, one row per transition. Minari's DataCollector
    stores T+1 rows (the reset info first), so the first row is dropped; T rows are kept as they
    are; anything else (scalars, other lengths, strings) is not per-step and is dropped."""
    out = {}
    for key, arr in infos.items():
        if arr.ndim == 0 or arr.dtype.kind not in "biuf":
            continue
        if arr.shape[0] == t + 1:
            out[key] = arr[1:]
        elif arr.shape[0] == t:
            out[key] = arr
    return out


def _check_minari_files(source: str, data_path: Path) -> None:
    """The two files minari reads, named when missing or broken (minari's own messages name
    neither: 'No data found in data path', a bare JSON error)."""
    meta = data_path / "metadata.json"
    if not meta.is_file():
        raise DataError(f"{source}: {meta}: file not found (a Minari dataset's metadata)")
    try:
        fields = json.loads(meta.read_text())
    except (OSError, ValueError) as e:
        raise DataError(f"{source}: {meta}: expected JSON, could not parse it ({e})") from e
    if not isinstance(fields, dict):
        raise DataError(f"{source}: {meta}: expected a JSON object, got {type(fields).__name__}")
    for name in ("observation_space", "action_space", "data_format"):
        if name not in fields:
            raise DataError(f"{source}: {meta}: field {name!r}: missing")
    if fields["data_format"] == "hdf5" and not (data_path / "main_data.hdf5").is_file():
        raise DataError(f"{source}: {data_path / 'main_data.hdf5'}: file not found")


def minari_dataset_dir(spec: str, root: str | None = None) -> Path:
    """The folder of Minari dataset ``spec``: ``spec`` itself when it is a directory, else
    the id's folder in the local root (see :func:`minari_root`); not checked to exist."""
    path = Path(spec).expanduser()
    return path if path.is_dir() else minari_root(root) / spec


def _minari_data_path(spec: str, root: str | None) -> Path:
    """The ``data/`` folder of Minari dataset ``spec`` (see :func:`minari_dataset_dir`)."""
    data_path = minari_dataset_dir(spec, root) / "data"
    if not data_path.is_dir():
        if Path(spec).expanduser().is_dir():
            raise DataError(f"{spec}: directory: expected a Minari dataset holding data/")
        raise _not_local(spec, minari_root(root))
    return data_path


def _check_box_spaces(source: str, ds: Any) -> None:
    """Refuse a dataset whose observation or action space is not a 1-D Box."""
    import gymnasium as gym

    for name, space in (("observations", ds.observation_space), ("actions", ds.action_space)):
        if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
            raise DataError(
                f"{source}: field {name!r}: expected a 1-D Box space, got {space} "
                "(dict/image spaces are not supported)"
            )


def _minari_episodes(source: str, data_path: Path, ds: Any) -> list[Any]:
    """All episodes of ``ds``, refused when they cannot be read or there are none."""
    try:
        episodes = list(ds.iterate_episodes())
    except Exception as e:
        raise DataError(f"{source}: Minari episodes at {data_path}: could not be read: {e}") from e
    if not episodes:
        raise DataError(f"{source}: episodes: expected at least one episode, got 0")
    return episodes


def _episode_transitions(
    source: str, ep: Any
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """One Minari episode as T transitions (its T+1 observations split into observations and
    next observations), and its per-step infos."""
    o = np.asarray(ep.observations)
    t = len(ep.rewards)
    if o.ndim != 2 or o.shape[0] != t + 1:
        raise DataError(
            f"{source}: episode {ep.id}: field 'observations': expected shape "
            f"({t + 1}, obs_dim) (T+1 rows for T={t} steps), got {o.shape}"
        )
    act = np.asarray(ep.actions)
    rew = np.asarray(ep.rewards)
    term = np.asarray(ep.terminations, dtype=bool)
    tr = np.asarray(ep.truncations, dtype=bool).copy()
    # Every episode ends: one that is neither terminated nor truncated at its last step was
    # cut off (minari's own collector marks these as truncated too).
    if t and not (tr[-1] or term[-1]):
        tr[-1] = True
    fields = dict(
        observations=o[:-1],
        actions=act,
        next_observations=o[1:],
        rewards=rew,
        terminations=term,
        truncations=tr,
    )
    return fields, _step_infos(_flatten_infos(ep.infos), t)


def _common_infos(infos: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """The info keys that are per-step, with one trailing shape, in every episode, concatenated
    over the episodes (sorted by key)."""
    first = infos[0]
    common = {
        key
        for key in first
        if all(key in i and i[key].shape[1:] == first[key].shape[1:] for i in infos)
    }
    return {k: np.concatenate([i[k] for i in infos]) for k in sorted(common)}


def load_minari(id_or_path: str | os.PathLike, root: str | None = None) -> ExpertDataset:
    """Read a local Minari dataset, by id (in the local root) or by the dataset's directory.

    Minari episodes store T+1 observations (the last is the observation after the final step);
    they are flattened to T transitions with ``next_observations = observations[1:]``. Infos that
    are per-step arrays in every episode are kept (see :func:`_step_infos`); others are dropped.
    """
    from minari import MinariDataset  # deferred: importing minari costs about a second

    source = str(id_or_path)
    data_path = _minari_data_path(source, root)
    _check_minari_files(source, data_path)
    try:
        ds = MinariDataset(data_path)
    except Exception as e:  # minari raises ValueError/KeyError/OSError for broken folders
        raise DataError(f"{source}: Minari dataset at {data_path}: could not be read: {e}") from e
    _check_box_spaces(source, ds)

    episodes = [_episode_transitions(source, ep) for ep in _minari_episodes(source, data_path, ds)]
    kept = [(fields, infos) for fields, infos in episodes if len(fields["rewards"]) > 0]
    if not kept:
        raise DataError(f"{source}: episodes: expected at least one step, got only empty episodes")
    lens = np.array([len(fields["rewards"]) for fields, _ in kept], dtype=np.int64)
    return ExpertDataset(
        **{name: np.concatenate([fields[name] for fields, _ in kept]) for name in kept[0][0]},
        episode_starts=np.concatenate([[0], np.cumsum(lens)[:-1]]),
        source=source,
        infos=_common_infos([infos for _, infos in kept]),
    )


# ------------------------------------------------------------------------------- D4RL HDF5


def _h5_numeric(f, path: Path, key: str) -> np.ndarray:
    import h5py

    node = f.get(key)
    if node is None:
        raise DataError(f"{path}: missing key {key!r} (D4RL layout: {', '.join(_D4RL_REQUIRED)})")
    if not isinstance(node, h5py.Dataset):
        raise DataError(f"{path}: field {key!r}: expected an array, got a {type(node).__name__}")
    arr = node[()]
    if not isinstance(arr, np.ndarray) or arr.dtype.kind not in "biuf":
        dtype = getattr(arr, "dtype", type(arr).__name__)
        raise DataError(f"{path}: field {key!r}: expected a numeric array, got dtype {dtype}")
    return arr


def _h5_infos(f, path: Path, n: int) -> dict[str, np.ndarray]:
    import h5py

    out: dict[str, np.ndarray] = {}
    group = f.get("infos")
    if group is None:
        return out
    if not isinstance(group, h5py.Group):
        raise DataError(f"{path}: field 'infos': expected a group of per-step arrays")

    def visit(name: str, node) -> None:
        if isinstance(node, h5py.Dataset):
            key = f"infos/{name}"
            arr = node[()]
            if not isinstance(arr, np.ndarray) or arr.ndim == 0 or arr.shape[0] != n:
                shape = getattr(arr, "shape", ())
                raise DataError(f"{path}: field {key!r}: expected shape ({n}, ...), got {shape}")
            if arr.dtype.kind not in "biuf":
                raise DataError(f"{path}: field {key!r}: expected numeric, got dtype {arr.dtype}")
            out[name] = arr

    group.visititems(visit)
    return out


def _check_d4rl_shapes(path: Path, raw: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Check the shapes of the D4RL fields; returns them with (N, 1) per-step columns as (N,)."""
    out = dict(raw)
    obs = out["observations"]
    if obs.ndim != 2 or obs.shape[0] == 0:
        raise DataError(
            f"{path}: field 'observations': expected shape (N, obs_dim), got {obs.shape}"
        )
    n = obs.shape[0]
    act = out["actions"]
    if act.ndim != 2 or act.shape[0] != n:
        raise DataError(f"{path}: field 'actions': expected shape ({n}, act_dim), got {act.shape}")
    for key in ("rewards", "terminals", "timeouts"):
        # Some D4RL writers store (N, 1); anything else is wrong.
        if out[key].shape == (n, 1):
            out[key] = out[key][:, 0]
        if out[key].shape != (n,):
            got = out[key].shape
            raise DataError(f"{path}: field {key!r}: expected shape ({n},), got {got}")
    return out


def _read_hdf5_fields(path: Path) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """The D4RL fields of the HDF5 file at ``path`` (``next_observations`` only when the file
    has it), shape-checked, and its per-step ``infos/*``."""
    import h5py

    if not path.is_file():
        raise DataError(f"{path}: file not found")
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise DataError(f"{path}: not a readable HDF5 file (corrupt or another format): {e}") from e
    with f:
        if "observations" not in f and any(k.startswith("episode_") for k in f):
            raise DataError(
                f"{path}: missing key 'observations': this looks like a Minari main_data.hdf5; "
                "pass the Minari dataset directory (the folder above data/) instead"
            )
        raw = {k: _h5_numeric(f, path, k) for k in _D4RL_REQUIRED}
        if "next_observations" in f:
            raw["next_observations"] = _h5_numeric(f, path, "next_observations")
        raw = _check_d4rl_shapes(path, raw)
        infos = _h5_infos(f, path, raw["observations"].shape[0])
    return raw, infos


def _next_observations(
    path: Path,
    obs: np.ndarray,
    stored: np.ndarray | None,
    ends: np.ndarray,
    truncs: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The next observations, the transitions to keep, and the truncation flags then: the file's
    own next observations (``stored``) keep every transition; without them, the last transition
    of a truncated episode has no valid next observation and is dropped (see
    :func:`load_d4rl_hdf5`)."""
    if stored is not None:
        if stored.shape != obs.shape:
            raise DataError(
                f"{path}: field 'next_observations': expected shape {obs.shape}, got {stored.shape}"
            )
        return stored, np.ones(obs.shape[0], dtype=bool), truncs
    end_idx = np.flatnonzero(ends)
    next_obs = np.empty_like(obs)
    next_obs[:-1] = obs[1:]
    next_obs[end_idx] = obs[end_idx]  # terminal: own obs (masked); truncated: dropped below
    keep = ~truncs
    # The transition before a dropped one is now the last of its episode: it is truncated.
    prev = np.flatnonzero(truncs) - 1
    prev = prev[(prev >= 0) & ~ends[np.maximum(prev, 0)]]
    truncs = truncs.copy()
    truncs[prev] = True
    return next_obs, keep, truncs


def _kept_episode_starts(path: Path, ends: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """The episode starts among the kept transitions; refused when none is kept."""
    episode_id = np.cumsum(np.concatenate([[0], ends[:-1]]))
    kept_ids = episode_id[keep]
    if kept_ids.size == 0:
        raise DataError(
            f"{path}: transitions: expected at least one transition with a valid next "
            "observation, got none (every episode is one timeout step long)"
        )
    return np.flatnonzero(np.concatenate([[True], kept_ids[1:] != kept_ids[:-1]]))


def load_d4rl_hdf5(path: str | os.PathLike) -> ExpertDataset:
    """Read a flat D4RL-layout HDF5 file.

    Keys: ``observations``, ``actions``, ``rewards``, ``terminals``, ``timeouts``, optional
    ``next_observations`` and optional per-step ``infos/*`` (``metadata/*`` is ignored). An
    episode ends where ``terminals | timeouts``; a trailing partial episode counts as truncated.

    Without ``next_observations``, the next observation is ``observations[i+1]`` within an episode.
    The last transition of an episode that ended by timeout (or trailing) then has no valid next
    observation and is **dropped**, as ``d4rl.qlearning_dataset`` does; the transition before it
    becomes the episode's last and is marked truncated. A terminal last step keeps its own
    observation as next observation (it is masked by the termination anyway).
    """
    path = Path(path)
    raw, infos = _read_hdf5_fields(path)
    obs = raw["observations"]
    n = obs.shape[0]
    src = str(path)
    terminals = _flags(src, "terminals", raw["terminals"], n)
    # A step flagged both terminal and timeout is a termination (nothing to bootstrap from).
    truncs = _flags(src, "timeouts", raw["timeouts"], n) & ~terminals
    truncs[-1] |= not terminals[-1]  # a trailing partial episode ends by truncation
    ends = terminals | truncs
    stored = raw.get("next_observations")
    next_obs, keep, truncs = _next_observations(path, obs, stored, ends, truncs)
    starts = _kept_episode_starts(path, ends, keep)
    return ExpertDataset(
        observations=obs[keep],
        actions=raw["actions"][keep],
        next_observations=next_obs[keep],
        rewards=raw["rewards"][keep],
        terminations=terminals[keep],
        truncations=truncs[keep],
        episode_starts=starts,
        source=src,
        infos={k: v[keep] for k, v in infos.items()},
    )


# ------------------------------------------------------------------------------------ npz


def save_npz(ds: ExpertDataset, path: str | os.PathLike) -> None:
    """Write ``ds`` to ``path`` in poil's npz format, atomically (temp file + ``os.replace``)."""
    path = Path(path)
    arrays: dict[str, np.ndarray] = {k: getattr(ds, k) for k in ARRAY_FIELDS}
    arrays.update({f"infos/{k}": v for k, v in ds.infos.items()})
    arrays["format"] = np.array(NPZ_FORMAT)
    arrays["source"] = np.array(ds.source)
    arrays["selection"] = np.array(ds.selection)
    from poil.io import atomic_write_bytes  # normal file permissions, fsync

    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


def load_npz(path: str | os.PathLike) -> ExpertDataset:
    """Read poil's npz format. ``source`` becomes ``"<path> (saved from <stored source>)"``, so
    errors name the file being read and provenance keeps where the data came from."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: file not found")
    try:
        z = np.load(path, allow_pickle=False)
    except Exception as e:  # zipfile.BadZipFile, ValueError, OSError
        raise DataError(f"{path}: not a readable npz file: {e}") from e
    try:
        with z:
            files = set(z.files)
            fmt = str(z["format"]) if "format" in files else NPZ_FORMAT
            if fmt != NPZ_FORMAT:
                raise DataError(f"{path}: field 'format': expected {NPZ_FORMAT!r}, got {fmt!r}")
            missing = [k for k in ARRAY_FIELDS if k not in files]
            if missing:
                raise DataError(
                    f"{path}: missing key {missing[0]!r} (poil npz keys: {', '.join(ARRAY_FIELDS)})"
                )
            arrays = {k: z[k] for k in ARRAY_FIELDS}
            infos = {k[len("infos/") :]: z[k] for k in sorted(files) if k.startswith("infos/")}
            stored = str(z["source"]) if "source" in files else ""
            selection = str(z["selection"]) if "selection" in files else "all"
    except DataError:
        raise
    except ValueError as e:
        # np.load refuses object arrays (pickles) with a ValueError.
        msg = f"{path}: could not read arrays (object arrays are not allowed): {e}"
        raise DataError(msg) from e
    except (zipfile.BadZipFile, zlib.error, OSError, EOFError, KeyError) as e:
        raise DataError(f"{path}: not a readable npz file (a member is damaged: {e})") from e
    source = f"{path} (saved from {stored})" if stored and stored != str(path) else str(path)
    return ExpertDataset(**arrays, source=source, infos=infos, selection=selection)
