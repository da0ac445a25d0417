"""Expert npz formats (tiny synthetic files in the documented layouts) and expert rollouts
written as Minari datasets."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from poil.data import DataError, load_dataset, load_expert
from poil.data.collect import collect, recorded_expert_sha256
from poil.envs.tasks import get_task

# ------------------------------------------------------------------ synthetic expert files


def berkeley_arrays(obs_dim=11, act_dim=3, hidden=8, seed=0, scale=0.3, bound=1.0) -> dict:
    """The Berkeley hw1 layout of shared/experts/mujoco/README.md: W (in, out), tanh, linear."""
    rng = np.random.default_rng(seed)
    sizes = [obs_dim, hidden, hidden, act_dim]
    z = {"n_layers": np.array(3)}
    for i in range(3):
        z[f"W{i}"] = (rng.normal(size=(sizes[i], sizes[i + 1])) * scale).astype(np.float32)
        z[f"b{i}"] = (rng.normal(size=sizes[i + 1]) * 0.1).astype(np.float32)
    z.update(
        obs_mean=rng.normal(size=obs_dim),
        obs_std=rng.uniform(0.5, 2.0, size=obs_dim),
        action_low=np.full(act_dim, -bound, np.float32),
        action_high=np.full(act_dim, bound, np.float32),
        hidden_activation=np.array("tanh"),
        output_activation=np.array("identity"),
        logstd_const=np.array([-1.0, -0.5, -2.0][:act_dim], np.float32),
        forward_pass=np.array("x = (obs - obs_mean) / obs_std; ..."),
        env=np.array("synthetic"),
        source=np.array("test"),
    )
    return z


def tqc_arrays(obs_dim=5, act_dim=2, hidden=6, seed=1) -> dict:
    """The TQC layout: relu hidden layers, tanh output, a log-std head on the last hidden layer."""
    z = berkeley_arrays(obs_dim, act_dim, hidden, seed)
    del z["logstd_const"]
    rng = np.random.default_rng(seed + 10)
    z.update(
        obs_mean=np.zeros(obs_dim),
        obs_std=np.ones(obs_dim),
        hidden_activation=np.array("relu"),
        output_activation=np.array("tanh"),
        W_logstd=(rng.normal(size=(hidden, act_dim)) * 0.1).astype(np.float32),
        b_logstd=np.array([-1.5, 5.0][:act_dim], np.float32),  # 5.0 is clipped to 2
    )
    return z


def dapg_arrays(obs_dim=6, act_dim=3, hidden=4, seed=2, log_std=-3.0) -> dict:
    """The DAPG layout of shared/experts/adroit/README.md: W (out, in), in/out normalisation."""
    rng = np.random.default_rng(seed)
    sizes = [obs_dim, hidden, hidden, act_dim]
    z = {"n_layers": np.array(3)}
    for i in range(3):
        z[f"W{i}"] = (rng.normal(size=(sizes[i + 1], sizes[i])) * 0.3).astype(np.float32)
        z[f"b{i}"] = (rng.normal(size=sizes[i + 1]) * 0.1).astype(np.float32)
    z.update(
        in_shift=rng.normal(size=obs_dim).astype(np.float32),
        in_scale=rng.uniform(0.5, 2.0, size=obs_dim).astype(np.float32),
        out_shift=(rng.normal(size=act_dim) * 0.1).astype(np.float32),
        out_scale=rng.uniform(0.2, 0.5, size=act_dim).astype(np.float32),
        log_std=np.full(act_dim, log_std),
        log_std_param=np.full(act_dim, log_std, np.float32),
        forward_pass=np.array('{"format": "dapg-mlp-npz/1"}'),
        meta_json=np.array("{}"),
    )
    return z


def write(path: Path, arrays: dict) -> str:
    np.savez(path, **arrays)
    return str(path)


def mlp_forward(z: dict, obs: np.ndarray) -> np.ndarray:
    """shared/experts/mujoco/README.md 'Minimal use', verbatim in spirit."""
    Ws = [z[f"W{i}"].astype(np.float64) for i in range(int(z["n_layers"]))]
    bs = [z[f"b{i}"].astype(np.float64) for i in range(int(z["n_layers"]))]
    act = {"relu": lambda v: np.maximum(v, 0), "tanh": np.tanh}[str(z["hidden_activation"])]
    h = (obs - z["obs_mean"]) / z["obs_std"]
    for W, b in zip(Ws[:-1], bs[:-1], strict=True):
        h = act(h @ W + b)
    y = h @ Ws[-1] + bs[-1]
    if str(z["output_activation"]) == "tanh":
        return np.tanh(y), h
    return np.clip(y, z["action_low"], z["action_high"]), y


def dapg_forward(z: dict, obs: np.ndarray) -> np.ndarray:
    """shared/experts/adroit/README.md forward pass, one observation at a time."""
    out = []
    for x in obs:
        h = (x - z["in_shift"]) / (z["in_scale"] + 1e-8)
        h = np.tanh(z["W0"] @ h + z["b0"])
        h = np.tanh(z["W1"] @ h + z["b1"])
        out.append((z["W2"] @ h + z["b2"]) * z["out_scale"] + z["out_shift"])
    return np.array(out)


# ---------------------------------------------------------------------------- formats


def test_berkeley_mean_action_matches_hand_forward(tmp_path):
    z = berkeley_arrays(scale=1.5)  # large weights: raw outputs leave [-1, 1]
    expert = load_expert(write(tmp_path / "b.npz", z))
    assert (expert.kind, expert.variant, expert.obs_dim, expert.act_dim) == (
        "mlp-npz",
        "berkeley",
        11,
        3,
    )
    assert len(expert.sha256) == 64
    obs = np.random.default_rng(3).normal(size=(50, 11)) * 3
    want, raw = mlp_forward(z, obs)
    assert np.abs(raw).max() > 1.0  # the clip is exercised
    np.testing.assert_allclose(expert.mean_action(obs), want, atol=1e-12)
    np.testing.assert_allclose(expert.mean_action(obs[0]), want[0], atol=1e-12)  # unbatched


def test_berkeley_sample_statistics_and_clipping(tmp_path):
    wide = load_expert(write(tmp_path / "wide.npz", berkeley_arrays(bound=100.0)))
    obs = np.random.default_rng(4).normal(size=(1, 11))
    batch = np.repeat(obs, 20000, axis=0)
    a, mean, log_std = wide.sample_action(batch, np.random.default_rng(0))
    std = np.exp([-1.0, -0.5, -2.0])
    np.testing.assert_allclose(log_std, np.broadcast_to([-1.0, -0.5, -2.0], a.shape), atol=1e-7)
    np.testing.assert_allclose(mean[0], wide.mean_action(obs)[0], atol=1e-12)
    # 5 standard errors: a fixed seed, but a tolerance a correct sampler always meets
    np.testing.assert_allclose(a.mean(0), mean[0], atol=5 * std.max() / np.sqrt(len(a)))
    np.testing.assert_allclose(a.std(0), std, rtol=0.05)

    tight = load_expert(write(tmp_path / "tight.npz", berkeley_arrays(scale=1.5)))
    many = np.random.default_rng(5).normal(size=(2000, 11)) * 3
    a, mean, _ = tight.sample_action(many, np.random.default_rng(1))
    assert a.min() >= -1.0 and a.max() <= 1.0
    assert np.abs(mean).max() > 1.0  # the returned mean is the Gaussian's, before clipping
    # same rng seed, same draws
    a2, _, _ = tight.sample_action(many, np.random.default_rng(1))
    np.testing.assert_array_equal(a, a2)


def test_tqc_mean_and_squashed_sample(tmp_path):
    z = tqc_arrays()
    expert = load_expert(write(tmp_path / "t.npz", z))
    assert (expert.kind, expert.variant) == ("mlp-npz", "tqc")
    obs = np.random.default_rng(6).normal(size=(20, 5))
    want, h_last = mlp_forward(z, obs)
    np.testing.assert_allclose(expert.mean_action(obs), want, atol=1e-12)

    x = obs[:1]
    _, h = mlp_forward(z, x)
    pre = h @ z["W2"].astype(np.float64) + z["b2"]
    want_ls = np.clip(h @ z["W_logstd"].astype(np.float64) + z["b_logstd"], -20, 2)
    assert want_ls[0, 1] == 2.0  # the clip at LOG_STD_MAX is exercised
    batch = np.repeat(x, 20000, axis=0)
    a, mean, log_std = expert.sample_action(batch, np.random.default_rng(0))
    np.testing.assert_allclose(log_std[0], want_ls[0], atol=1e-12)
    np.testing.assert_allclose(mean[0], np.tanh(pre[0]), atol=1e-12)
    assert np.abs(a).max() <= 1.0
    u = np.arctanh(np.clip(a[:, 0], -1 + 1e-12, 1 - 1e-12))  # dim 0 rarely saturates
    sd0 = np.exp(want_ls[0, 0])
    assert abs(u.mean() - pre[0, 0]) < 5 * sd0 / np.sqrt(len(u))
    assert abs(u.std() - sd0) < 0.05 * sd0


def test_dapg_mean_and_sample(tmp_path):
    z = dapg_arrays()
    expert = load_expert(write(tmp_path / "d.npz", z))
    assert (expert.kind, expert.obs_dim, expert.act_dim) == ("dapg", 6, 3)
    obs = np.random.default_rng(7).normal(size=(30, 6))
    want = dapg_forward(z, obs)
    assert np.abs(want).max() < 1.0  # within bounds: the mean is not clipped here
    # float32 weights, float64 maths: agrees with the float64 reference exactly
    np.testing.assert_allclose(expert.mean_action(obs), want, atol=1e-9)

    batch = np.repeat(obs[:1], 20000, axis=0)
    a, mean, log_std = expert.sample_action(batch, np.random.default_rng(0))
    np.testing.assert_allclose(mean[0], want[0], atol=1e-9)
    np.testing.assert_allclose(log_std, -3.0)
    sd = np.exp(-3.0)
    np.testing.assert_allclose(a.mean(0), want[0], atol=5 * sd / np.sqrt(len(a)))
    np.testing.assert_allclose(a.std(0), sd, rtol=0.05)

    noisy = load_expert(write(tmp_path / "noisy.npz", dapg_arrays(log_std=1.0)))
    a, mean, _ = noisy.sample_action(batch, np.random.default_rng(1))
    assert a.min() == -1.0 and a.max() == 1.0  # clipped to the Adroit bounds, D4RL-style
    np.testing.assert_allclose(mean[0], want[0], atol=1e-9)


def test_expert_bad_inputs(tmp_path):
    with pytest.raises(DataError, match="file not found"):
        load_expert(tmp_path / "none.npz")

    z = berkeley_arrays()
    del z["b1"]
    path = write(tmp_path / "missing.npz", z)
    with pytest.raises(DataError) as err:
        load_expert(path)
    assert path in str(err.value) and "missing key 'b1'" in str(err.value)
    assert "mlp-npz" in str(err.value)

    z = dapg_arrays()
    del z["out_scale"]
    with pytest.raises(DataError, match="missing key 'out_scale' \\(dapg"):
        load_expert(write(tmp_path / "dapg_missing.npz", z))

    z = berkeley_arrays()
    z["W1"] = np.zeros((7, 8), np.float32)  # layer 0 has 8 outputs
    with pytest.raises(DataError, match="field 'W1': expected 8 inputs"):
        load_expert(write(tmp_path / "chain.npz", z))

    z = berkeley_arrays()
    z["hidden_activation"] = np.array("gelu")
    with pytest.raises(DataError, match="field 'hidden_activation'"):
        load_expert(write(tmp_path / "act.npz", z))

    with pytest.raises(DataError) as err:
        load_expert(write(tmp_path / "unknown.npz", {"weights": np.zeros(3)}))
    assert "unknown expert format" in str(err.value) and "'weights'" in str(err.value)

    with pytest.raises(DataError, match="field 'format': .*got 'other/9'"):
        load_expert(write(tmp_path / "other.npz", {"format": np.array("other/9")}))
    with pytest.raises(DataError, match="missing key 'n_layers' .poil-actor/1"):
        load_expert(write(tmp_path / "actor.npz", {"format": np.array("poil-actor/1")}))

    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"garbage")
    with pytest.raises(DataError, match="not a readable npz"):
        load_expert(garbage)

    z = berkeley_arrays()
    z["obs_mean"] = np.array([None] * 11, dtype=object)
    with pytest.raises(DataError, match="field 'obs_mean': expected a plain array"):
        load_expert(write(tmp_path / "pickled.npz", z))

    expert = load_expert(write(tmp_path / "ok.npz", berkeley_arrays()))
    with pytest.raises(DataError, match=r"expected shape \(B, 11\)"):
        expert.mean_action(np.zeros((2, 5)))


# ---------------------------------------------------------------------------- collect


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
