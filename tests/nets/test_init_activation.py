"""The policy network's initialisation (flax's default, PyTorch's nn.Linear default) and
activation: what each gives, recorded with a run only where set, carried by exported policies."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from poil.data.expert_policy import ACTIVATIONS as NUMPY_ACTIVATIONS
from poil.data.policy_file import as_expert
from poil.nets.mlp import ACTIVATIONS, MLP
from poil.nets.policy import PolicySpec, init_policy
from poil.training.config import TrainConfig


def _layers(init: str, in_dim: int = 400, width: int = 300):
    params = MLP((width, 2), layer_init=init).init(jax.random.PRNGKey(0), jnp.zeros((1, in_dim)))
    return params["params"]["dense_0"], params["params"]["dense_1"], in_dim, width


def test_torch_init_is_uniform_within_one_over_root_fan_in_for_kernel_and_bias():
    first, second, in_dim, width = _layers("torch")
    for layer, fan_in in ((first, in_dim), (second, width)):
        bound = 1.0 / np.sqrt(fan_in)
        for leaf in (layer["kernel"], layer["bias"]):
            assert np.abs(np.asarray(leaf)).max() <= bound
        assert np.abs(np.asarray(layer["kernel"])).max() > 0.99 * bound  # all of the interval
    kernel = np.asarray(first["kernel"])
    # U(-b, b) has std b / sqrt(3); 120 000 draws pin it to well under 1%
    np.testing.assert_allclose(kernel.std(), 1.0 / np.sqrt(3 * in_dim), rtol=0.01)
    assert np.asarray(first["bias"]).std() > 0.5 / np.sqrt(3 * in_dim)


def test_flax_init_is_lecun_normal_with_zero_bias():
    first, _, in_dim, _ = _layers("flax")
    assert not np.asarray(first["bias"]).any()
    # truncated normal of variance 1/fan_in (flax rescales the truncation to keep it)
    np.testing.assert_allclose(np.asarray(first["kernel"]).std(), 1 / np.sqrt(in_dim), rtol=0.02)


@pytest.mark.parametrize("name", sorted(ACTIVATIONS))
def test_numpy_activations_equal_the_networks(name):
    assert set(NUMPY_ACTIVATIONS) >= set(ACTIVATIONS)
    x = np.linspace(-6, 6, 101)
    want = np.asarray(ACTIVATIONS[name](jnp.asarray(x, jnp.float32)))
    np.testing.assert_allclose(NUMPY_ACTIVATIONS[name](x), want, rtol=1e-5, atol=1e-6)


def test_the_activation_is_the_networks_nonlinearity():
    spec = PolicySpec(3, 2, (4,), activation="tanh")
    params = init_policy(jax.random.PRNGKey(1), spec)["net"]
    x = jnp.linspace(-2, 2, 3)[None]
    h = jnp.tanh(x @ params["dense_0"]["kernel"] + params["dense_0"]["bias"])
    want = h @ params["dense_1"]["kernel"] + params["dense_1"]["bias"]
    got = spec.network.apply({"params": params}, x)
    np.testing.assert_allclose(got, want, rtol=1e-6)
    with pytest.raises(ValueError, match="activation: expected one of relu, tanh, elu, silu"):
        PolicySpec(3, 2, activation="sigmoid")


def test_defaults_are_left_out_of_the_record_and_a_setting_is_kept():
    default = TrainConfig.build(algo="bc", dataset="d.npz")
    assert "init" not in default.to_json() and "activation" not in default.to_json()
    torch = TrainConfig.build(algo="bc", dataset="d.npz", init="torch", activation="tanh")
    record = torch.to_json()
    assert (record["init"], record["activation"]) == ("torch", "tanh")
    assert TrainConfig.from_json(record) == torch and torch.digest() != default.digest()
    assert TrainConfig.from_json(default.to_json()) == default
    with pytest.raises(ValueError, match="init"):
        TrainConfig.build(algo="bc", dataset="d.npz", init="xavier").validate()


@pytest.mark.parametrize("activation", ["tanh", "elu"])
def test_an_exported_policy_of_another_activation_acts_the_same_as_an_expert(
    two_demos_path, tmp_path, activation
):
    import poil
    from poil.cli import main
    from poil.training.run import train
    from tests.pendulum import tiny_config

    cfg = tiny_config(
        two_demos_path, algo="bc", steps=20, chunk=20, eval_every=20, seeds=1, hidden=(8,)
    )
    cfg = TrainConfig.from_json({**cfg.to_json(), "activation": activation, "init": "torch"})
    run = tmp_path / "run"
    train(cfg, run, progress=False)
    file = tmp_path / "p.npz"
    main(["export", str(run), "--out", str(file)])
    policy, expert = poil.load_policy(file), as_expert(file)
    obs = np.random.default_rng(0).normal(size=(5, policy.obs_dim)).astype(np.float32)
    np.testing.assert_allclose(expert.mean_action(obs), policy.act(obs), rtol=1e-5, atol=1e-5)
    assert f"--activation {activation} --init torch" in repr(policy)
