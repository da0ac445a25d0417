"""Expert npz formats (``poil.data.expert_files``, ``poil.data.expert_policy``): tiny synthetic
files in the documented layouts, read against hand-written forward passes."""

from __future__ import annotations

import numpy as np
import pytest

from poil.data import DataError, load_expert
from tests.expert_files import berkeley_arrays, dapg_arrays, tqc_arrays, write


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
