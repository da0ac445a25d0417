"""The fused loop: scan equals a plain Python loop, member i of a vmapped grid equals a solo run."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from poil.algos import get_algorithm
from poil.nets.policy import PolicySpec
from poil.training.loop import Trainer, member_devices, member_keys, wrap_schedule
from poil.types import DataStats

SPEC = PolicySpec(4, 2, hidden=(16, 16))
STATS = DataStats(jnp.zeros(4), jnp.ones(4), -jnp.ones(2), jnp.ones(2))


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(64, 4)).astype(np.float32)
    return {"observations": obs, "actions": np.tanh(obs[:, :2]).astype(np.float32)}


def make(data, algo="poil", hps=None, seeds=(0,), members="auto"):
    a = get_algorithm(algo)
    hps = hps or [a.default_hparams()] * len(seeds)
    cfg = a.make_config(SPEC)
    return Trainer(a, cfg, hps, list(seeds), data, STATS, batch_size=8, members=members)


def assert_same(x, y, exact):
    """``map`` compiles every member as the same one-member program: bit-identical numbers;
    ``vmap`` batches members, which may round differently in the last bits."""
    if exact:
        np.testing.assert_array_equal(x, y)
    else:
        np.testing.assert_allclose(x, y, rtol=1e-4, atol=1e-5)


def leaves(tree):
    return [np.asarray(x) for x in jax.tree.leaves(tree)]


def test_scan_equals_python_loop(data):
    trainer = make(data)
    state, _ = trainer.run(trainer.init(), 5)

    a = get_algorithm("poil")
    cfg, hp = a.make_config(SPEC), a.default_hparams()
    k_algo, key = member_keys(0)
    s = a.init(k_algo, cfg, hp, STATS)
    update = jax.jit(lambda s, b: a.update(cfg, s, b, hp))
    for _ in range(5):
        key, sub = jax.random.split(key)
        idx = jax.random.randint(sub, (8,), 0, 64)
        s, _ = update(s, {k: jnp.asarray(v)[idx] for k, v in data.items()})
    for x, y in zip(leaves(state.algo_state), leaves(s), strict=True):
        np.testing.assert_allclose(x[0], y, rtol=2e-5, atol=1e-6)


@pytest.mark.parametrize("members", ["map", "vmap"])
def test_grid_member_equals_solo_run(data, members):
    a = get_algorithm("poil")
    hps = [a.hparams_cls(beta=jnp.float32(b)) for b in (0.2, 0.2, 1.0)]
    grid = make(data, hps=hps, seeds=(0, 1, 2), members=members)
    gstate, gmetrics = grid.run(grid.init(), 20)
    for i, (seed, hp) in enumerate(zip((0, 1, 2), hps, strict=True)):
        solo = make(data, hps=[hp], seeds=(seed,), members=members)
        sstate, smetrics = solo.run(solo.init(), 20)
        for x, y in zip(leaves(gstate.algo_state), leaves(sstate.algo_state), strict=True):
            assert_same(x[i], y[0], exact=members == "map")
        # A member whose chunk was cut across the two devices averages its parts' means.
        np.testing.assert_allclose(gmetrics["loss"][i], smetrics["loss"][0], rtol=1e-5)


def test_same_seed_same_numbers_and_seeds_differ(data):
    one, two = make(data, seeds=(0, 1)), make(data, seeds=(0, 1))
    s1, m1 = one.run(one.init(), 10)
    s2, m2 = two.run(two.init(), 10)
    for x, y in zip(leaves(s1.algo_state), leaves(s2.algo_state), strict=True):
        np.testing.assert_array_equal(x, y)
    assert m1["loss"][0] != m1["loss"][1]


@pytest.mark.parametrize("algo", ["poil", "bc", "bc_mse"])
def test_update_changes_params_and_metrics_are_finite(data, algo):
    trainer = make(data, algo=algo)
    init = trainer.init()
    before = leaves(init.algo_state.params["net"])
    state, metrics = trainer.run(init, 3)
    after = leaves(state.algo_state.params["net"])
    assert any(not np.allclose(b, c) for b, c in zip(before, after, strict=True))
    assert all(np.isfinite(v).all() for v in metrics.values())
    assert int(state.algo_state.step[0]) == 3


@pytest.mark.parametrize("mode", ["map", "vmap"])
@pytest.mark.parametrize("members", [2, 5])
def test_members_split_across_devices_equal_one_device(data, members, mode):
    """Two CPU devices (conftest): an even and an odd member count (5: member 2's chunk runs
    half on each device) give one device's numbers, and the state keeps exactly ``members``
    rows in member order. A cut member's chunk mean is the weighted mean of its two parts,
    which rounds differently in the last bits."""
    assert jax.local_device_count() >= 2
    a = get_algorithm("poil")
    seeds = list(range(members))
    hps = [a.default_hparams()] * members
    cfg = a.make_config(SPEC)
    split = Trainer(a, cfg, hps, seeds, data, STATS, batch_size=8, members=mode)
    one = Trainer(
        a, cfg, hps, seeds, data, STATS, batch_size=8, devices=jax.devices()[:1], members=mode
    )
    assert len(split._devices) == 2 and len(one._devices) == 1
    s_split, m_split = split.run(split.init(), 30)
    s_split, m_split = split.run(s_split, 31)  # from the joined state; 31 cuts 5 x 31 unevenly
    s_one, m_one = one.run(one.run(one.init(), 30)[0], 31)
    for x, y in zip(leaves(s_split), leaves(s_one), strict=True):
        assert x.shape == y.shape and x.shape[0] == members
        assert_same(x, y, exact=mode == "map")
    for k in m_one:
        assert m_split[k].shape == (members,)
        np.testing.assert_allclose(m_split[k], m_one[k], rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize(
    "members,devices,length",
    [(3, 2, 1000), (27, 2, 1000), (5, 3, 7), (2, 2, 10), (4, 4, 3), (7, 1, 5)],
)
def test_wrap_schedule_balances_the_devices_and_runs_every_update_once(members, devices, length):
    plans = wrap_schedule(members, devices, length)
    assert len(plans) == devices
    done = {m: [] for m in range(members)}  # (device, position, updates) of each member's parts
    loads = []
    for d, p in enumerate(plans):
        parts = (
            ([(p.head[0], p.head[1], 0)] if p.head else [])
            + [(m, length, 1) for m in range(members)[p.whole]]
            + ([(p.tail[0], p.tail[1], 2)] if p.tail else [])
        )
        loads.append(sum(u for _, u, _ in parts))
        for m, u, position in parts:
            done[m].append((d, position, u))
    assert max(loads) - min(loads) <= 1 and sum(loads) == members * length
    for parts in done.values():
        assert sum(u for *_, u in parts) == length
        if len(parts) == 2:  # a head at the start of device d + 1, its tail at the end of d
            (d_tail, pos_tail, _), (d_head, pos_head, _) = sorted(parts)
            assert d_head == d_tail + 1 and pos_head == 0 and pos_tail == 2
    assert [len(member_devices(m)) for m in (1, 2, 3, 27)] == [1, 2, 2, 2]
    with pytest.raises(ValueError, match="devices <= members"):
        wrap_schedule(2, 3, 10)


def test_auto_member_mode_is_map_on_cpu(data):
    assert jax.default_backend() == "cpu"
    assert make(data).member_mode == "map"
    assert make(data, members="vmap").member_mode == "vmap"
