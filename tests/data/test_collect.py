"""Expert rollouts written as Minari datasets (``poil.data.collect``), from tiny synthetic
expert files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from poil.data import DataError, load_dataset, load_expert
from poil.data.collect import collect, recorded_expert_sha256
from poil.envs.tasks import get_task
from tests.expert_files import berkeley_arrays, dapg_arrays, write


@pytest.fixture(scope="module")
def hopper_expert(tmp_path_factory) -> str:
    # Small random weights: the hopper falls within some tens of steps, keeping rollouts short.
    return write(tmp_path_factory.mktemp("expert") / "hopper_berkeley.npz", berkeley_arrays())


@pytest.fixture(scope="module")
def collected(tmp_path_factory, hopper_expert) -> Path:
    """One root with the datasets the collect tests read: mean, sample, sample with 2 workers."""
    root = tmp_path_factory.mktemp("minari")
    kw = dict(seed=3, root=str(root), progress=False)
    collect(hopper_expert, "hopper", episodes=2, actions="mean", dataset_id="test/mean-v0", **kw)
    for workers in (1, 2):
        collect(
            hopper_expert,
            "hopper",
            episodes=3,
            actions="sample",
            dataset_id=f"test/sample-w{workers}-v0",
            workers=workers,
            **kw,
        )
    return root


def test_collect_mean_round_trip(collected, hopper_expert, monkeypatch):
    import minari

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(collected))
    mds = minari.load_dataset("test/mean-v0")
    meta = mds.storage.metadata
    hopper = get_task("hopper")
    assert mds.total_episodes == 2
    assert (meta["ref_min_score"], meta["ref_max_score"]) == (hopper.ref_min, hopper.ref_max)
    expert = load_expert(hopper_expert)
    assert expert.sha256 in meta["description"] and "poil collect" in meta["description"]
    assert meta["poil"]["expert_sha256"] == expert.sha256
    assert recorded_expert_sha256(collected / "test" / "mean-v0") == expert.sha256
    assert recorded_expert_sha256(collected / "test") is None  # not a collected dataset
    assert meta["poil"]["versions"]["mujoco"] == meta["requirements"][-1].split("==")[1]
    assert [m["seed"] for m in mds.storage.get_episode_metadata([0, 1])] == [3, 4]
    episodes = list(mds.iterate_episodes())
    for ep in episodes:
        want = expert.mean_action(ep.observations[:-1]).astype(np.float32)
        np.testing.assert_array_equal(ep.actions, want)
        assert ep.terminations[-1] or ep.truncations[-1]

    ds = load_dataset("test/mean-v0")  # by id, from $MINARI_DATASETS_PATH
    obs = [e.observations.astype(np.float32) for e in episodes]
    np.testing.assert_array_equal(ds.observations, np.concatenate([o[:-1] for o in obs]))
    np.testing.assert_array_equal(ds.next_observations, np.concatenate([o[1:] for o in obs]))
    np.testing.assert_array_equal(ds.actions, np.concatenate([e.actions for e in episodes]))
    np.testing.assert_array_equal(ds.episode_lengths, [len(e.rewards) for e in episodes])
    assert "action_mean" not in ds.infos
    ds.validate_for(hopper)


def test_collect_sample_infos(collected, hopper_expert):
    ds = load_dataset("test/sample-w1-v0", root=str(collected))
    expert = load_expert(hopper_expert)
    assert {"action_mean", "action_log_std"} <= set(ds.infos)
    # the info of transition t is the Gaussian the action was drawn from, at observation t
    _, mean, log_std = expert.sample_action(ds.observations, np.random.default_rng(0))
    np.testing.assert_allclose(ds.infos["action_mean"], mean, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ds.infos["action_log_std"], log_std, atol=1e-6)
    assert np.abs(ds.actions).max() <= 1.0
    assert not np.allclose(ds.actions, np.clip(mean, -1, 1))  # sampled, not the mean
    ds.validate_for(get_task("hopper"))


def test_collect_workers_do_not_change_the_data(collected):
    import minari

    one = minari.MinariDataset(collected / "test" / "sample-w1-v0" / "data")
    two = minari.MinariDataset(collected / "test" / "sample-w2-v0" / "data")
    assert one.total_episodes == two.total_episodes == 3
    for a, b in zip(one.iterate_episodes(), two.iterate_episodes(), strict=True):
        for name in ("observations", "actions", "rewards", "terminations", "truncations"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        assert a.infos.keys() == b.infos.keys()
        for key in a.infos:
            np.testing.assert_array_equal(a.infos[key], b.infos[key])
    ids = range(3)
    assert list(one.storage.get_episode_metadata(ids)) == list(
        two.storage.get_episode_metadata(ids)
    )
    poil1, poil2 = one.storage.metadata["poil"], two.storage.metadata["poil"]
    assert poil1.pop("command").replace("-w1-", "-w2-") == poil2.pop("command")  # ids differ
    assert poil1 == poil2
    assert not [p for p in collected.iterdir() if p.name.startswith(".")]  # parts cleaned up


@pytest.mark.parametrize("envs", [1, 2])
def test_collect_equals_a_plain_step_loop(hopper_expert, tmp_path, monkeypatch, envs):
    """Episodes stepped together, one batched expert call per step (fewer environments than
    episodes, so episodes end and start out of order), give exactly what one environment
    stepped by hand gives: reset(seed + i), noise from default_rng([seed, i]), infos of the
    reset-info keys (zeros on the reset row) and the expert's Gaussian."""
    import minari

    from poil.data import expert_rollout

    monkeypatch.setattr(expert_rollout, "ENVS_PER_WORKER", envs)
    monkeypatch.setattr(expert_rollout, "FLUSH_EPISODES", 2)  # several writes
    kw = dict(episodes=5, actions="sample", seed=7, root=str(tmp_path), progress=False)
    out = collect(hopper_expert, "hopper", dataset_id="test/s-v0", **kw)
    expert, task = load_expert(hopper_expert), get_task("hopper")
    env = task.make_env()
    stored = list(minari.MinariDataset(Path(out) / "data").iterate_episodes())
    assert len(stored) == 5
    for i, ep in enumerate(stored):
        obs, info = env.reset(seed=7 + i)
        rng = np.random.default_rng([7, i])
        keys = [k for k, v in info.items() if np.asarray(v).dtype.kind in "biuf"]
        observations, actions, rewards, means, infos = [obs], [], [], [], {k: [0.0] for k in keys}
        done = False
        while not done:
            a, mean, _ = expert.sample_action(obs, rng)
            action = np.clip(a.astype(np.float32), -1.0, 1.0)
            obs, reward, terminated, truncated, info = env.step(action)
            observations.append(obs), actions.append(action), rewards.append(reward)
            means.append(mean.astype(np.float32))
            for k in keys:
                infos[k].append(info.get(k, 0.0))
            done = terminated or truncated
        np.testing.assert_array_equal(ep.observations, np.stack(observations))
        np.testing.assert_array_equal(ep.actions, np.stack(actions))
        np.testing.assert_array_equal(ep.rewards, rewards)
        assert ep.terminations[-1] == terminated and ep.truncations[-1] == truncated
        np.testing.assert_array_equal(ep.infos["action_mean"][1:], np.stack(means))
        assert not ep.infos["action_mean"][0].any()
        for k in keys:
            np.testing.assert_array_equal(ep.infos[k], np.asarray(infos[k], ep.infos[k].dtype))
    env.close()


@pytest.mark.parametrize(
    ("task_name", "steps"),
    [("hopper", 19), ("walker2d", 15), ("halfcheetah", 40), ("door", 30), ("pen", 40)],
)
def test_rollouts_stepped_as_a_batch_equal_env_step(tmp_path, task_name, steps):
    """Collection steps every task through ``poil.envs.batch.batched`` where it can, and records
    exactly what ``env.step`` one environment at a time records (``batched=False``): the same
    observations, actions, rewards, terminations, truncations and infos (the reset info's keys,
    ``x_position`` and ``z_distance_from_origin`` for locomotion, and the expert's Gaussian),
    dtypes included. Short time limits, so that episodes truncate as well as terminate, and
    fewer environments than episodes, so that lanes restart out of order."""
    import dataclasses

    from poil.data.expert_rollout import rollout_episodes
    from poil.envs.batch import batched

    task = dataclasses.replace(get_task(task_name), max_episode_steps=steps)
    env = task.make_env()
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    assert batched([env], threads=1) is not None  # the default path is the batch's
    z = berkeley_arrays(obs_dim=obs_dim, act_dim=act_dim)
    z["logstd_const"] = np.full(act_dim, -1.0, np.float32)
    expert = load_expert(write(tmp_path / "expert.npz", z))
    runs = {}
    for stepped in (True, False):
        buffers: list = []
        rollout_episodes(
            task, expert, range(5), "sample", 7, buffers.extend, False, envs=2, batched=stepped
        )
        runs[stepped] = buffers
    assert len(runs[True]) == len(runs[False]) == 5
    ends = set()
    for a, b in zip(runs[True], runs[False], strict=True):
        assert a.seed == b.seed
        for name in ("observations", "actions", "rewards", "terminations", "truncations"):
            x, y = getattr(a, name), getattr(b, name)
            np.testing.assert_array_equal(x, y, err_msg=name)
            assert x.dtype == y.dtype, name
        assert list(a.infos) == list(b.infos)
        for key in a.infos:
            np.testing.assert_array_equal(a.infos[key], b.infos[key], err_msg=key)
            assert a.infos[key].dtype == b.infos[key].dtype, key
        ends.add("terminated" if a.terminations[-1] else "truncated")
    # Both endings stepped where the task has both (halfcheetah and door never terminate).
    both = {"terminated", "truncated"}
    assert ends == ({"truncated"} if task_name in ("halfcheetah", "door") else both)
    if task_name in ("hopper", "walker2d"):
        assert {"x_position", "z_distance_from_origin"} <= set(runs[True][0].infos)
    elif task_name == "halfcheetah":
        assert "x_position" in runs[True][0].infos


def test_collect_refuses_overwrite_and_bad_inputs(collected, hopper_expert, tmp_path):
    kw = dict(episodes=1, actions="mean", seed=0, root=str(collected), progress=False)
    with pytest.raises(DataError, match="already exists"):
        collect(hopper_expert, "hopper", dataset_id="test/mean-v0", **kw)
    before = load_dataset("test/mean-v0", root=str(collected)).num_episodes
    out = collect(hopper_expert, "hopper", dataset_id="test/mean-v0", overwrite=True, **kw)
    assert out == str(collected / "test" / "mean-v0")
    assert (before, load_dataset(out).num_episodes) == (2, 1)

    small = write(tmp_path / "small.npz", berkeley_arrays(obs_dim=5))
    with pytest.raises(DataError) as err:
        collect(small, "hopper", dataset_id="test/x-v0", **kw)
    assert small in str(err.value) and "obs_dim 11" in str(err.value)
    with pytest.raises(DataError, match="dataset id"):
        collect(hopper_expert, "hopper", dataset_id="no-version", **kw)
    assert not (collected / "test" / "x-v0").exists()


def test_collect_leaves_nothing_beside_its_dataset(hopper_expert, tmp_path):
    root = tmp_path / "minari"
    kw = dict(episodes=3, actions="mean", seed=0, root=str(root), progress=False, workers=2)
    collect(hopper_expert, "hopper", dataset_id="test/m-v0", **kw)
    assert sorted(p.name for p in root.iterdir()) == ["test"]
    assert sorted(p.name for p in (root / "test").iterdir()) == [
        "m-v0",
        "namespace_metadata.json",
    ]


def test_a_failing_collection_worker_stops_the_collection(hopper_expert, tmp_path):
    """A worker that fails reports its traceback and the collection raises (never hangs)."""
    import dataclasses

    from poil.data.collect_workers import collect_in_workers

    expert = dataclasses.replace(load_expert(hopper_expert), path=tmp_path / "gone.npz")
    writes = []
    with pytest.raises(RuntimeError, match="a worker failed: .*gone.npz: file not found"):
        collect_in_workers(get_task("hopper"), expert, 4, "mean", 0, writes.append, 2, False)
    assert writes == []


def test_collect_pen_dapg(tmp_path):
    """Adroit pen with a DAPG-format expert: 100-step episodes ending on a pen drop."""
    path = write(tmp_path / "pen.npz", dapg_arrays(obs_dim=45, act_dim=24, log_std=-1.0))
    root = tmp_path / "root"
    out = collect(
        path,
        "pen",
        episodes=1,
        actions="sample",
        seed=0,
        dataset_id="test/pen-v0",
        root=str(root),
        progress=False,
    )
    ds = load_dataset(out)
    pen = get_task("pen")
    assert 1 <= ds.num_transitions <= pen.max_episode_steps
    assert ds.terminations[-1] or (ds.truncations[-1] and ds.num_transitions == 100)
    assert ds.infos["action_mean"].shape == (ds.num_transitions, 24)
    ds.validate_for(pen)
    import minari

    meta = minari.MinariDataset(Path(out) / "data").storage.metadata
    assert meta["ref_max_score"] == pen.ref_max and "pen drops" in meta["description"]


def test_collect_into_a_relative_root(hopper_expert, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    kw = dict(episodes=3, actions="mean", seed=0, progress=False)
    out = collect(hopper_expert, "hopper", dataset_id="test/r-v0", root="minari", **kw)
    assert Path(out) == (tmp_path / "minari" / "test" / "r-v0")
    assert load_dataset(out).num_episodes == 3
