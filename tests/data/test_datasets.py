"""poil.data datasets and readers, on data the tests write themselves (Minari via its
DataCollector, the D4RL layout via h5py, poil's npz)."""

from __future__ import annotations

import warnings
from pathlib import Path

import gymnasium as gym
import h5py
import numpy as np
import pytest

from poil.data import (
    DataError,
    ExpertDataset,
    load_d4rl_hdf5,
    load_dataset,
    load_minari,
    load_npz,
    minari_dataset_dir,
    save_npz,
)
from poil.envs.tasks import UnknownTaskError, get_task
from tests.random_demos import write_minari_hopper

# ------------------------------------------------------------------------------- helpers


def make_ds(lengths=(3, 4, 2), obs_dim=3, act_dim=2, seed=0, **overrides) -> ExpertDataset:
    """A synthetic dataset: episode e has lengths[e] steps, the first terminates, the rest are
    truncated; reward of row i is i (so returns are easy to compute by hand)."""
    rng = np.random.default_rng(seed)
    n = sum(lengths)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    ends = starts + np.array(lengths) - 1
    term = np.zeros(n, bool)
    trunc = np.zeros(n, bool)
    term[ends[0]] = True
    trunc[ends[1:]] = True
    fields = dict(
        observations=rng.normal(size=(n, obs_dim)),
        actions=rng.uniform(-1, 1, size=(n, act_dim)),
        next_observations=rng.normal(size=(n, obs_dim)),
        rewards=np.arange(n, dtype=np.float64),
        terminations=term,
        truncations=trunc,
        episode_starts=starts,
        source="synthetic",
        infos={"action_mean": rng.normal(size=(n, act_dim))},
    )
    fields.update(overrides)
    return ExpertDataset(**fields)


# ---------------------------------------------------------------------------- ExpertDataset


def test_dataset_properties_and_dtypes():
    ds = make_ds()
    assert ds.observations.dtype == np.float32 and ds.rewards.dtype == np.float32
    assert ds.terminations.dtype == bool and ds.episode_starts.dtype == np.int64
    assert (ds.num_transitions, ds.num_episodes, ds.obs_dim, ds.act_dim) == (9, 3, 3, 2)
    np.testing.assert_array_equal(ds.episode_lengths, [3, 4, 2])
    # rewards are the row index: episode sums 0+1+2, 3+..+6, 7+8
    np.testing.assert_array_equal(ds.episode_returns(), [3.0, 18.0, 15.0])
    assert ds.episode_returns().dtype == np.float64


def test_obs_stats_hand_computed():
    obs = np.array([[0.0, 1.0], [2.0, 1.0], [4.0, 1.0], [6.0, 1.0]])
    ds = make_ds(lengths=(4,), obs_dim=2, observations=obs, next_observations=obs, infos={})
    mean, std = ds.obs_stats(eps=1e-3)
    np.testing.assert_allclose(mean, [3.0, 1.0])
    np.testing.assert_allclose(std, [np.sqrt(5.0) + 1e-3, 1e-3], rtol=1e-6)
    assert mean.dtype == np.float32 and std.dtype == np.float32


def test_select_traj_and_demos():
    ds = make_ds()
    assert ds.select() is ds
    t2 = ds.select(traj=2)  # 1-based: the second episode, rows 3..6
    assert t2.selection == "traj=2" and t2.num_episodes == 1
    np.testing.assert_array_equal(t2.rewards, [3, 4, 5, 6])
    np.testing.assert_array_equal(t2.episode_starts, [0])
    np.testing.assert_array_equal(t2.observations, ds.observations[3:7])
    np.testing.assert_array_equal(t2.infos["action_mean"], ds.infos["action_mean"][3:7])
    assert t2.truncations[-1] and not t2.terminations.any()
    d2 = ds.select(demos=2)
    assert d2.selection == "demos=2"
    np.testing.assert_array_equal(d2.episode_starts, [0, 3])
    assert d2.num_transitions == 7
    last = ds.select(traj=3)
    np.testing.assert_array_equal(last.rewards, [7, 8])
    assert d2.select(traj=1).selection == "demos=2,traj=1"


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"traj": 7}, "traj=7"),
        ({"traj": 0}, "traj=0"),
        ({"demos": 0}, "demos=0"),
        ({"demos": 4}, "demos=4"),
    ],
)
def test_select_out_of_range(kwargs, needle):
    with pytest.raises(DataError) as err:
        make_ds().select(**kwargs)
    msg = str(err.value)
    assert "synthetic" in msg and "3 episodes" in msg and needle in msg


def test_select_both_is_an_error():
    with pytest.raises(DataError, match="at most one of traj=, demos= and episodes="):
        make_ds().select(traj=1, demos=2)


@pytest.mark.parametrize("field", ["observations", "actions", "next_observations", "rewards"])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_nan_inf_name_field_and_row(field, bad):
    ds = make_ds()
    arr = np.array(getattr(ds, field), dtype=np.float64)
    arr[5] = bad
    with pytest.raises(DataError) as err:
        make_ds(**{field: arr})
    msg = str(err.value)
    assert f"synthetic: field {field!r}" in msg and "row 5" in msg
    assert ("NaN" if np.isnan(bad) else "inf") in msg


def test_wrong_dtype_and_shape():
    ds = make_ds()
    with pytest.raises(DataError, match=r"field 'actions': .*got dtype <U"):
        make_ds(actions=ds.actions.astype(str))
    with pytest.raises(DataError, match=r"field 'actions': expected shape \(9, act_dim\)"):
        make_ds(actions=ds.actions[:-1])
    with pytest.raises(DataError, match=r"field 'next_observations': expected shape \(9, 3\)"):
        make_ds(next_observations=ds.next_observations[:, :2])
    with pytest.raises(DataError, match=r"field 'rewards': expected shape \(9,\)"):
        make_ds(rewards=np.zeros((9, 2)))
    with pytest.raises(DataError, match=r"field 'observations'"):
        make_ds(observations=np.zeros((0, 3)))
    with pytest.raises(DataError, match=r"field 'infos/action_mean': expected shape \(9, \.\.\.\)"):
        make_ds(infos={"action_mean": np.zeros((8, 2))})


def test_episode_structure_checked():
    with pytest.raises(DataError, match="field 'episode_starts'"):
        make_ds(episode_starts=np.array([1, 3, 7]))
    with pytest.raises(DataError, match="field 'episode_starts'"):
        make_ds(episode_starts=np.array([0, 7, 3]))
    term = np.zeros(9, bool)
    term[1] = True  # inside episode 0 (rows 0..2)
    with pytest.raises(DataError, match=r"field 'terminations': .*row 1, inside episode 0"):
        make_ds(terminations=term)
    with pytest.raises(DataError, match=r"field 'truncations': expected 0/1 flags"):
        make_ds(truncations=np.full(9, 0.5))


def test_validate_for_task():
    hopper = get_task("hopper")  # Hopper-v5: obs 11, act 3, bounds [-1, 1]
    ok = make_ds(obs_dim=11, act_dim=3, infos={})
    ok.validate_for(hopper)
    with pytest.raises(DataError) as err:
        make_ds(obs_dim=5, act_dim=3, infos={}).validate_for(hopper)
    assert "synthetic: field 'observations'" in str(err.value)
    assert "obs_dim 11" in str(err.value) and "got obs_dim 5" in str(err.value)
    with pytest.raises(DataError, match=r"field 'actions': expected act_dim 3 .*got act_dim 2"):
        make_ds(obs_dim=11, act_dim=2, infos={}).validate_for(hopper)

    actions = np.array(ok.actions)
    actions[4, 1] = 1.0 + 5e-7  # within the 1e-6 tolerance (float32 rounding)
    make_ds(obs_dim=11, act_dim=3, infos={}, actions=actions).validate_for(hopper)
    actions[6, 2] = 1.5
    with pytest.raises(DataError) as err:
        make_ds(obs_dim=11, act_dim=3, infos={}, actions=actions).validate_for(hopper)
    msg = str(err.value)
    assert "field 'actions'" in msg and "[-1, 1]" in msg and "1.5 at row 6, column 2" in msg


def test_unknown_task():
    with pytest.raises(UnknownTaskError) as err:
        get_task("hoppper")
    assert "'hoppper'" in str(err.value) and "hopper" in str(err.value)


# -------------------------------------------------------------------------------- npz


def test_npz_round_trip(tmp_path):
    ds = make_ds().select(demos=2)
    path = tmp_path / "sub" / "d.npz"
    save_npz(ds, path)
    assert [p.name for p in path.parent.iterdir()] == ["d.npz"]  # no temp file left behind
    back = load_npz(path)
    for name in (
        "observations",
        "actions",
        "next_observations",
        "rewards",
        "terminations",
        "truncations",
        "episode_starts",
    ):
        np.testing.assert_array_equal(getattr(back, name), getattr(ds, name))
        assert getattr(back, name).dtype == getattr(ds, name).dtype
    assert back.infos.keys() == ds.infos.keys()
    np.testing.assert_array_equal(back.infos["action_mean"], ds.infos["action_mean"])
    assert back.selection == "demos=2"
    assert back.source == f"{path} (saved from synthetic)"
    assert load_dataset(str(path)).num_transitions == ds.num_transitions
    save_npz(back, path)  # overwrite in place is atomic too
    assert load_npz(path).num_episodes == 2


def test_npz_bad_inputs(tmp_path):
    ds = make_ds()
    missing = tmp_path / "missing.npz"
    arrays = {k: getattr(ds, k) for k in ("observations", "actions", "rewards")}
    np.savez(missing, **arrays)
    with pytest.raises(DataError) as err:
        load_npz(missing)
    assert str(missing) in str(err.value) and "missing key 'next_observations'" in str(err.value)

    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"not a zip file at all")
    with pytest.raises(DataError, match="not a readable npz"):
        load_npz(garbage)

    pickled = tmp_path / "pickled.npz"
    save_npz(ds, pickled)
    z = dict(np.load(pickled))
    z["observations"] = np.array([object()] * ds.num_transitions, dtype=object)
    np.savez(pickled, **z)
    with pytest.raises(DataError, match="object arrays"):
        load_npz(pickled)

    bad_nan = tmp_path / "nan.npz"
    save_npz(ds, bad_nan)
    z = dict(np.load(bad_nan))
    z["rewards"][2] = np.nan
    np.savez(bad_nan, **z)
    with pytest.raises(DataError, match=rf"{bad_nan}.*field 'rewards'.*NaN in row 2"):
        load_npz(bad_nan)


# ------------------------------------------------------------------------------ dispatch


def test_load_dataset_dispatch_errors(tmp_path, minari_root):
    for name in ("nope.npz", "nope.hdf5", "nope.h5"):
        with pytest.raises(DataError, match="file not found"):
            load_dataset(str(tmp_path / name))
    with pytest.raises(DataError, match="file not found"):
        load_dataset(str(tmp_path / "no" / "such" / "dir"))
    other = tmp_path / "x.pkl"
    other.write_bytes(b"")
    with pytest.raises(DataError, match=r"x\.pkl: file type"):
        load_dataset(str(other))
    empty_dir = tmp_path / "not_minari"
    empty_dir.mkdir()
    with pytest.raises(DataError, match="without data/"):
        load_dataset(str(empty_dir))


def test_non_local_minari_id(tmp_path, minari_root):
    with pytest.raises(DataError) as err:
        load_dataset("D4RL/pen/expert-v2")
    msg = str(err.value)
    assert "D4RL/pen/expert-v2" in msg and str(minari_root) in msg
    assert "minari download D4RL/pen/expert-v2" in msg  # Minari's own namespace
    assert "Nothing is downloaded" in msg and "it holds none" in msg
    other_root = tmp_path / "elsewhere"
    with pytest.raises(DataError, match=f"not in {other_root}"):
        load_dataset("D4RL/pen/expert-v2", root=str(other_root))


# -------------------------------------------------------------------------------- Minari


def test_minari_by_id_and_by_path(minari_root):
    mds = write_minari_hopper("test/hopper-random-v0")
    episodes = list(mds.iterate_episodes())
    lengths = [len(ep.rewards) for ep in episodes]
    assert lengths[1] == 5 and lengths[3] == 7

    ds = load_dataset("test/hopper-random-v0")
    by_path = load_dataset(str(minari_root / "test" / "hopper-random-v0"))
    assert ds.source == "test/hopper-random-v0"
    assert by_path.source == str(minari_root / "test" / "hopper-random-v0")
    np.testing.assert_array_equal(ds.observations, by_path.observations)
    # The folder an id and a path name is the same one (what collect's metadata sits in).
    assert minari_dataset_dir("test/hopper-random-v0") == minari_root / "test" / "hopper-random-v0"
    assert minari_dataset_dir(str(minari_root / "test" / "hopper-random-v0")) == (
        minari_root / "test" / "hopper-random-v0"
    )

    assert ds.num_episodes == 4 and ds.num_transitions == sum(lengths)
    np.testing.assert_array_equal(ds.episode_lengths, lengths)
    np.testing.assert_array_equal(ds.episode_starts, np.concatenate([[0], np.cumsum(lengths)[:-1]]))
    for e, ep in enumerate(episodes):
        rows = slice(ds.episode_starts[e], ds.episode_starts[e] + lengths[e])
        obs = ep.observations.astype(np.float32)
        np.testing.assert_array_equal(ds.observations[rows], obs[:-1])
        np.testing.assert_array_equal(ds.next_observations[rows], obs[1:])  # shifted within ep
        np.testing.assert_array_equal(ds.actions[rows], ep.actions)
        np.testing.assert_array_equal(ds.rewards[rows], ep.rewards.astype(np.float32))
        np.testing.assert_array_equal(ds.terminations[rows], ep.terminations)
        np.testing.assert_array_equal(ds.truncations[rows], ep.truncations)
    ends = ds.episode_starts + ds.episode_lengths - 1
    # episodes 0, 2 fell (terminated); 1, 3 were cut (truncated): kept apart
    np.testing.assert_array_equal(ds.terminations[ends], [True, False, True, False])
    np.testing.assert_array_equal(ds.truncations[ends], [False, True, False, True])
    assert ds.terminations.sum() == 2 and ds.truncations.sum() == 2
    # the next observation across a boundary is not the next episode's first observation
    assert not np.array_equal(ds.next_observations[ends[0]], ds.observations[ends[0] + 1])
    ds.validate_for(get_task("hopper"))


def test_minari_infos_per_step(minari_root):
    """Infos with T+1 rows (reset row first) lose the reset row; T rows are kept; others drop."""
    import minari
    from minari.data_collector.episode_buffer import EpisodeBuffer

    env = gym.make("Hopper-v5")
    rng = np.random.default_rng(0)
    buffers = []
    for t in (3, 2):
        buffers.append(
            EpisodeBuffer(
                observations=list(rng.normal(size=(t + 1, 11))),
                actions=list(rng.uniform(-1, 1, size=(t, 3)).astype(np.float32)),
                rewards=list(rng.normal(size=t)),
                terminations=[False] * (t - 1) + [True],
                truncations=[False] * t,
                infos={
                    "with_reset": np.arange(t + 1, dtype=np.float64) + 10 * t,
                    "per_step": np.stack([np.arange(t), -np.arange(t)], 1).astype(np.int64),
                    "nested": {"q": np.arange(t + 1, dtype=np.float32)},
                },
            )
        )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        minari.create_dataset_from_buffers("test/infos-v0", buffers, env=env)
    ds = load_minari("test/infos-v0")
    assert set(ds.infos) == {"with_reset", "per_step", "nested/q"}
    np.testing.assert_array_equal(ds.infos["with_reset"], [31, 32, 33, 21, 22])
    np.testing.assert_array_equal(ds.infos["per_step"][:, 0], [0, 1, 2, 0, 1])
    np.testing.assert_array_equal(ds.infos["nested/q"], [1, 2, 3, 1, 2])


def test_minari_corrupt_dataset(minari_root):
    data = minari_root / "test" / "broken-v0" / "data"
    data.mkdir(parents=True)
    (data / "metadata.json").write_text("{not json")
    with pytest.raises(DataError, match=r"test/broken-v0: .*metadata.json: expected JSON"):
        load_dataset("test/broken-v0")


# ---------------------------------------------------------------------------- D4RL HDF5


def write_d4rl(path: Path, *, next_obs: bool, n_obs: int = 3, **overrides) -> dict:
    """Three episodes: rows 0-2 end terminal, rows 3-6 end by timeout, rows 7-8 trailing."""
    rng = np.random.default_rng(1)
    n = 9
    terminals = np.zeros(n, bool)
    timeouts = np.zeros(n, bool)
    terminals[2] = True
    timeouts[6] = True
    data = {
        "observations": rng.normal(size=(n, n_obs)).astype(np.float32),
        "actions": rng.uniform(-1, 1, size=(n, 2)).astype(np.float32),
        "rewards": np.arange(n, dtype=np.float32),
        "terminals": terminals,
        "timeouts": timeouts,
        "infos/action_mean": rng.normal(size=(n, 2)).astype(np.float32),
        "infos/qpos": np.arange(n, dtype=np.float64)[:, None] * np.ones((1, 4)),
        "metadata/algorithm": np.bytes_(b"DAPG"),
    }
    if next_obs:
        data["next_observations"] = rng.normal(size=(n, n_obs)).astype(np.float32)
    data.update(overrides)
    with h5py.File(path, "w") as f:
        for key, value in data.items():
            if value is not None:
                f[key] = value
    return data


def test_d4rl_with_next_observations(tmp_path):
    path = tmp_path / "d.hdf5"
    raw = write_d4rl(path, next_obs=True)
    ds = load_dataset(str(path))
    assert ds.source == str(path)
    assert ds.num_transitions == 9  # nothing dropped when next_observations is stored
    np.testing.assert_array_equal(ds.episode_starts, [0, 3, 7])
    np.testing.assert_array_equal(ds.next_observations, raw["next_observations"])
    np.testing.assert_array_equal(np.flatnonzero(ds.terminations), [2])
    np.testing.assert_array_equal(np.flatnonzero(ds.truncations), [6, 8])  # timeout + trailing
    assert set(ds.infos) == {"action_mean", "qpos"}
    np.testing.assert_array_equal(ds.infos["qpos"][:, 0], np.arange(9))


def test_d4rl_without_next_observations_drops_timeout_last_step(tmp_path):
    path = tmp_path / "d.h5"
    raw = write_d4rl(path, next_obs=False)
    ds = load_d4rl_hdf5(path)
    obs = raw["observations"]
    # kept rows: 0,1,2 (terminal kept) | 3,4,5 (6 dropped: timeout) | 7 (8 dropped: trailing)
    kept = [0, 1, 2, 3, 4, 5, 7]
    np.testing.assert_array_equal(ds.observations, obs[kept])
    np.testing.assert_array_equal(ds.rewards, kept)
    np.testing.assert_array_equal(ds.episode_starts, [0, 3, 6])
    np.testing.assert_array_equal(ds.next_observations, obs[[1, 2, 2, 4, 5, 6, 8]])
    np.testing.assert_array_equal(np.flatnonzero(ds.terminations), [2])
    np.testing.assert_array_equal(np.flatnonzero(ds.truncations), [5, 6])
    np.testing.assert_array_equal(ds.infos["qpos"][:, 0], kept)
    np.testing.assert_array_equal(ds.infos["action_mean"], raw["infos/action_mean"][kept])


def test_d4rl_terminal_and_timeout_and_one_step_episode(tmp_path):
    path = tmp_path / "d.hdf5"
    terminals = np.zeros(9, bool)
    timeouts = np.zeros(9, bool)
    terminals[[2, 6]] = True
    timeouts[[3, 6, 8]] = True  # row 3: a one-step timeout episode; row 6: both flags
    write_d4rl(path, next_obs=False, terminals=terminals, timeouts=timeouts.astype(np.float32))
    ds = load_d4rl_hdf5(path)
    # episodes: 0-2 terminal | 3 timeout, one step, dropped whole | 4-6 terminal | 7-8 timeout
    np.testing.assert_array_equal(ds.rewards, [0, 1, 2, 4, 5, 6, 7])
    np.testing.assert_array_equal(ds.episode_starts, [0, 3, 6])
    np.testing.assert_array_equal(np.flatnonzero(ds.terminations), [2, 5])
    np.testing.assert_array_equal(np.flatnonzero(ds.truncations), [6])


@pytest.mark.parametrize(
    ("overrides", "needle"),
    [
        ({"timeouts": None}, "missing key 'timeouts'"),
        ({"actions": np.array([b"a"] * 9)}, "field 'actions': expected a numeric array"),
        ({"actions": np.zeros((8, 2), np.float32)}, r"field 'actions': expected shape \(9,"),
        ({"rewards": np.zeros((9, 2), np.float32)}, r"field 'rewards': expected shape \(9,\)"),
        ({"terminals": np.full(9, 2.0)}, "field 'terminals': expected 0/1 flags"),
        ({"infos/qpos": np.zeros((4, 4))}, r"field 'infos/qpos': expected shape \(9, \.\.\.\)"),
        (
            {"observations": np.where(np.arange(9)[:, None] == 4, np.nan, np.ones((9, 3)))},
            "field 'observations': expected finite values, got NaN in row 4",
        ),
        (
            {"rewards": np.where(np.arange(9) == 1, np.inf, 0.0)},
            "field 'rewards': expected finite values, got inf in row 1",
        ),
    ],
)
def test_d4rl_bad_inputs(tmp_path, overrides, needle):
    path = tmp_path / "bad.hdf5"
    write_d4rl(path, next_obs=True, **overrides)
    with pytest.raises(DataError) as err:
        load_dataset(str(path))
    assert str(path) in str(err.value)
    assert err.match(needle)


def test_d4rl_corrupt_and_minari_file(tmp_path, minari_root):
    garbage = tmp_path / "garbage.hdf5"
    garbage.write_bytes(b"\x00garbage" * 100)
    with pytest.raises(DataError, match=rf"{garbage}: not a readable HDF5 file"):
        load_dataset(str(garbage))
    write_minari_hopper("test/h-v0", stop_at=(3,))
    main = minari_root / "test" / "h-v0" / "data" / "main_data.hdf5"
    with pytest.raises(DataError, match="looks like a Minari main_data.hdf5"):
        load_dataset(str(main))


def test_the_digest_changes_with_any_single_value_anywhere():
    """A property over random positions (a seeded loop): any one value of any array training
    reads, at any row (far past the first hundred too), changes the digest; so does one more
    episode, and the same arrays give the same digest."""
    import dataclasses

    lengths = (120, 90, 150, 80)
    ds = make_ds(lengths)
    base = ds.digest()
    assert make_ds(lengths).digest() == base
    rng = np.random.default_rng(7)
    n = sum(lengths)
    for _ in range(40):
        name = str(rng.choice(["observations", "actions", "next_observations", "rewards"]))
        arr = getattr(ds, name).copy()
        index = (int(rng.integers(n)),) + tuple(int(rng.integers(d)) for d in arr.shape[1:])
        arr[index] += np.float32(0.5)
        changed = dataclasses.replace(ds, **{name: arr})
        assert changed.digest() != base, (name, index)
    # How an episode ends: the third terminated instead of truncated (the flags are checked
    # to sit on episode ends, so only such a change is possible).
    end = sum(lengths[:3]) - 1
    term, trunc = ds.terminations.copy(), ds.truncations.copy()
    term[end], trunc[end] = True, False
    assert dataclasses.replace(ds, terminations=term, truncations=trunc).digest() != base
    assert make_ds((*lengths, 10)).digest() != base  # one episode more
    assert make_ds((*lengths[:-1], 79)).digest() != base  # the last one step shorter
