"""MCNN: the neural gas against a direct reference, nearest-memory search, interpolation limits."""

import jax.numpy as jnp
import numpy as np
import pytest

from poil.algos import mcnn
from poil.algos.memories import GasConfig, build_memories, growing_neural_gas, nearest_index
from poil.nets.policy import PolicySpec, init_policy


def reference_gas(obs, num_nodes, seed, cfg):
    """neupy 0.6.5 GrowingNeuralGas.train_epoch written directly (dicts and sets, float64)."""
    rng = np.random.default_rng(seed)
    weights = {i: w.astype(np.float64) for i, w in enumerate(obs[rng.choice(len(obs), num_nodes)])}
    error = dict.fromkeys(weights, 0.0)
    edges: dict[frozenset, int] = {}
    nbrs = {i: set() for i in weights}
    counts = {"deleted": 0, "inserted": 0}
    for updates, x in enumerate(obs[rng.permutation(len(obs))].astype(np.float64), start=1):
        ids = sorted(weights)
        dist = np.array([np.linalg.norm(weights[i] - x) for i in ids])
        order = np.argsort(dist, kind="stable")
        w, s = ids[order[0]], ids[order[1]]
        error[w] += dist[order[0]]
        weights[w] = weights[w] + cfg.step * (x - weights[w])
        edges[frozenset((w, s))] = 0
        nbrs[w].add(s)
        nbrs[s].add(w)
        for v in list(nbrs[w]):
            e = frozenset((w, v))
            if edges[e] >= cfg.max_edge_age:
                del edges[e]
                nbrs[w].discard(v)
                nbrs[v].discard(w)
                if not nbrs[v]:
                    del weights[v], error[v], nbrs[v]
                    counts["deleted"] += 1
            else:
                edges[e] += 1
                weights[v] = weights[v] + cfg.neighbour_step * (x - weights[v])
        if updates % cfg.n_iter_before_neuron_added == 0 and len(weights) < num_nodes:
            q = max(weights, key=lambda i: error[i])
            f = max(nbrs[q], key=lambda i: error[i])
            error[q] *= cfg.after_split_error_decay_rate
            error[f] *= cfg.after_split_error_decay_rate
            r = min(set(range(num_nodes)) - set(weights))
            counts["inserted"] += 1
            weights[r], error[r], nbrs[r] = 0.5 * (weights[q] + weights[f]), 0.0, set()
            del edges[frozenset((q, f))]
            nbrs[q].discard(f)
            nbrs[f].discard(q)
            for a in (q, f):
                edges[frozenset((a, r))] = 0
                nbrs[a].add(r)
                nbrs[r].add(a)
        for i in error:
            error[i] *= cfg.error_decay_rate
    ids = sorted(weights)
    return np.stack([weights[i] for i in ids]), {frozenset(e) for e in edges}, ids, counts


@pytest.mark.parametrize(
    "cfg",
    [GasConfig(max_edge_age=2, n_iter_before_neuron_added=20), GasConfig()],
    ids=["pruning-and-insertion", "neupy-defaults"],
)
def test_neural_gas_matches_a_direct_implementation(cfg):
    rng = np.random.default_rng(3)
    obs = np.concatenate([rng.normal(size=(150, 3)), rng.normal(size=(150, 3)) + 4.0])
    obs = obs.astype(np.float32)
    got = growing_neural_gas(obs, 12, seed=5, cfg=cfg)
    want_w, want_edges, ids, counts = reference_gas(obs, 12, seed=5, cfg=cfg)
    assert got.evictions == 0
    np.testing.assert_allclose(got.weights, want_w, atol=1e-4)
    got_edges = {frozenset((ids[i], ids[j])) for i, j in got.edges}
    assert got_edges == want_edges
    if cfg.max_edge_age == 2:  # this setting must exercise node deletion and insertion
        assert counts["deleted"] > 0 and counts["inserted"] > 0


@pytest.mark.parametrize("block", [1, 4, 64])
def test_neural_gas_storage_order_changes_nothing(block):
    # Clusters in 20 dimensions (so whole blocks are skipped after a chunk of dimensions) and
    # repeated points (so distances tie and neupy's lowest-index rule decides).
    rng = np.random.default_rng(4)
    centres = rng.normal(size=(5, 20)) * 6.0
    distinct = (centres[rng.integers(0, 5, 40)] + rng.normal(size=(40, 20))).astype(np.float32)
    obs = distinct[rng.integers(0, 40, 500)]
    cfg = GasConfig(max_edge_age=2, n_iter_before_neuron_added=20, block=block)
    got = growing_neural_gas(obs, 32, seed=1, cfg=cfg)
    want_w, want_edges, ids, counts = reference_gas(obs, 32, seed=1, cfg=cfg)
    np.testing.assert_allclose(got.weights, want_w, atol=1e-4)
    assert {frozenset((ids[i], ids[j])) for i, j in got.edges} == want_edges
    assert counts["deleted"] > 0 and counts["inserted"] > 0


def test_neural_gas_follows_a_ring():
    rng = np.random.default_rng(0)
    t = rng.uniform(0, 2 * np.pi, 3000)
    obs = np.stack([np.cos(t), np.sin(t)], axis=1) + 0.02 * rng.normal(size=(3000, 2))
    gas = growing_neural_gas(obs, 40, seed=0)
    radius = np.linalg.norm(gas.weights, axis=1)
    assert len(gas.weights) >= 30 and np.all(np.abs(radius - 1.0) < 0.15)
    lengths = np.linalg.norm(gas.weights[gas.edges[:, 0]] - gas.weights[gas.edges[:, 1]], axis=1)
    assert np.median(lengths) < 0.5  # edges join neighbours along the ring, not across it


def test_nearest_index_matches_brute_force():
    rng = np.random.default_rng(1)
    points = rng.normal(size=(1000, 7)).astype(np.float32)
    queries = rng.normal(size=(333, 7)).astype(np.float32)
    want = np.argmin(((queries[:, None] - points[None]) ** 2).sum(-1), axis=1)
    got = nearest_index(queries, points, query_block=100, point_block=128)
    np.testing.assert_array_equal(got, want)


def test_memories_are_data_points_and_rows_find_themselves():
    rng = np.random.default_rng(2)
    obs = rng.normal(size=(400, 4)).astype(np.float32)
    actions = rng.uniform(-1, 1, size=(400, 2)).astype(np.float32)
    mem = build_memories(obs, actions, fraction=0.1, seed=0)
    assert 2 <= len(mem.observations) <= 40
    np.testing.assert_array_equal(mem.observations, obs[mem.data_index])
    np.testing.assert_array_equal(mem.actions, actions[mem.data_index])
    # a memory's own row has it as nearest memory (distance 0)
    np.testing.assert_array_equal(
        mem.observations[mem.row_memory[mem.data_index]], mem.observations
    )


def test_hard_tanh_and_beta_schedule():
    x = jnp.array([-3.0, -1.0, 0.3, 1.0, 2.0])
    np.testing.assert_allclose(mcnn.hard_tanh(x, 0.0), [-1, -1, 0.3, 1, 1], atol=1e-6)
    np.testing.assert_allclose(mcnn.hard_tanh(x, 1.0), x, atol=1e-6)
    np.testing.assert_allclose(mcnn.hard_tanh(x, 0.5), [-2, -1, 0.3, 1, 1.5], atol=1e-6)
    steps = jnp.array([0.0, 9.0, 10.0, 55.0, 99.0, 100.0, 5000.0])
    np.testing.assert_allclose(
        mcnn.beta_schedule(steps), [0.99, 0.99, 0.891, 0.495, 0.099, 0.0, 0.0], atol=1e-6
    )


def test_interpolation_limits():
    spec = PolicySpec(3, 2, hidden=(8,))
    cfg = mcnn.Config(spec, lipschitz=0.7)
    params = init_policy(jnp.zeros(2, jnp.uint32), spec)
    params["net"] = cfg.network.init(jnp.zeros(2, jnp.uint32), jnp.zeros((1, 3)))["params"]
    params["lam"] = jnp.float32(1.0)
    obs = jnp.array([[0.5, -0.2, 0.1], [0.0, 0.0, 0.0]])
    mem_action = jnp.array([[0.3, -0.9], [0.1, 0.2]])
    # d = 0: exactly the memory's action
    at_memory = mcnn.interpolate(cfg, params, obs, obs, mem_action, jnp.zeros(()))
    np.testing.assert_allclose(at_memory, mem_action, atol=1e-6)
    # far from the memory: L times the clipped network output
    far = mcnn.interpolate(cfg, params, obs, obs + 100.0, mem_action, jnp.zeros(()))
    net = jnp.clip(cfg.network.apply({"params": params["net"]}, obs), -1, 1)
    np.testing.assert_allclose(far, 0.7 * net, atol=1e-6)
    # in between: the convex mix with weight e^(-10 lambda d)
    shift = jnp.array([[0.05, 0.0, 0.0]] * 2)
    mid = mcnn.interpolate(cfg, params, obs, obs + shift, mem_action, jnp.zeros(()))
    w = np.exp(-10 * 0.05)
    np.testing.assert_allclose(mid, w * mem_action + (1 - w) * 0.7 * net, atol=1e-5)


def test_act_uses_the_nearest_memory_on_raw_observations():
    spec = PolicySpec(2, 1, hidden=(4,))
    cfg = mcnn.Config(spec)
    params = init_policy(jnp.zeros(2, jnp.uint32), spec, obs_std=np.array([100.0, 1.0]))
    params["net"] = cfg.network.init(jnp.zeros(2, jnp.uint32), jnp.zeros((1, 2)))["params"]
    params["lam"] = jnp.float32(1.0)
    params["memory_observations"] = jnp.array([[0.0, 0.0], [10.0, 3.0]])
    params["memory_actions"] = jnp.array([[-0.5], [0.5]])
    # (6, 0): raw distances 6 and sqrt(16 + 9) = 5 pick memory 1, where normalised distances
    # (0.06 and ~3) would pick memory 0. (4, 0): raw 4 and 6.7 pick memory 0.
    obs = jnp.array([[0.0, 0.0], [10.0, 3.0], [4.0, 0.0], [6.0, 0.0]])
    idx = mcnn.nearest_memory(params, obs)
    np.testing.assert_array_equal(np.asarray(idx), [0, 1, 0, 1])
    actions = mcnn.act(cfg, params, obs[:2])
    np.testing.assert_allclose(actions[:, 0], [-0.5, 0.5], atol=1e-6)


def test_prepared_memories_are_cached_and_rebuilt_when_the_data_changes(tmp_path):
    import dataclasses

    from poil.algos import get_algorithm
    from poil.training.loop import Trainer
    from poil.types import DataStats

    algo = get_algorithm("mcnn")
    rng = np.random.default_rng(0)
    data = {
        "observations": rng.normal(size=(200, 3)).astype(np.float32),
        "actions": rng.uniform(-1, 1, (200, 2)).astype(np.float32),
    }
    stats = DataStats(jnp.zeros(3), jnp.ones(3), -jnp.ones(2), jnp.ones(2))
    cfg = algo.make_config(PolicySpec(3, 2, hidden=(8,)))
    cache = tmp_path / "prepared.npz"

    def trainer(a, d):
        return Trainer(a, cfg, [a.default_hparams()], [0], d, stats, 8, prepare_cache=cache)

    built = trainer(algo, data)
    assert cache.exists()
    assert built.prepare_s > 0  # what the run records in timing.jsonl

    def refuse(*_):
        raise AssertionError("prepare ran although its output was cached")

    cached = trainer(dataclasses.replace(algo, prepare=refuse), data)
    assert cached.prepare_s is None  # read, not built
    for k in ("memory_observations", "memory_actions"):
        np.testing.assert_array_equal(cached.stats.aux[k], built.stats.aux[k])
    np.testing.assert_array_equal(cached.data["mem_actions"], built.data["mem_actions"])

    changed = {**data, "actions": -data["actions"]}
    with pytest.raises(AssertionError, match="prepare ran"):
        trainer(dataclasses.replace(algo, prepare=refuse), changed)


def test_the_memory_weight_uses_the_distance_between_normalised_states():
    """d = ||z(s) - z(s_m)|| with z the stored normalisation: with a std of 4 along the first
    axis, a raw shift of 0.2 there is a distance of 0.05 (weight e^(-0.5)), not 0.2 (e^(-2))."""
    spec = PolicySpec(2, 1, hidden=(4,))
    cfg = mcnn.Config(spec, lipschitz=1.0)
    params = init_policy(
        jnp.zeros(2, jnp.uint32), spec, obs_mean=np.array([3.0, -1.0]), obs_std=np.array([4.0, 0.5])
    )
    params["net"] = cfg.network.init(jnp.zeros(2, jnp.uint32), jnp.zeros((1, 2)))["params"]
    params["lam"] = jnp.float32(1.0)
    obs = jnp.array([[1.0, 2.0]])
    mem_action = jnp.array([[0.4]])
    net = np.clip(
        cfg.network.apply({"params": params["net"]}, mcnn.normalize_obs(params, obs)), -1, 1
    )
    for shift, d in (([0.2, 0.0], 0.05), ([0.0, 0.2], 0.4), ([0.6, 0.15], np.hypot(0.15, 0.3))):
        got = mcnn.interpolate(
            cfg, params, obs, obs + jnp.array([shift]), mem_action, jnp.zeros(())
        )
        w = np.exp(-10 * d)
        np.testing.assert_allclose(got, w * 0.4 + (1 - w) * net, rtol=1e-5, atol=1e-6)
