"""Policy heads: log-probabilities against closed forms and a numerical density check."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from poil.nets.policy import (
    PolicySpec,
    act,
    distribution,
    gaussian_log_prob,
    init_policy,
    log_prob,
    normalize_action,
    to_env_action,
)


def test_gaussian_log_prob_closed_form():
    mean, log_std, x = jnp.array([0.5, -1.0]), jnp.array([0.0, np.log(2.0)]), jnp.array([1.0, 0.0])
    expected = sum(
        -0.5 * ((xi - m) / s) ** 2 - np.log(s) - 0.5 * np.log(2 * np.pi)
        for xi, m, s in zip([1.0, 0.0], [0.5, -1.0], [1.0, 2.0], strict=True)
    )
    assert float(gaussian_log_prob(mean, log_std, x)) == pytest.approx(expected, rel=1e-6)


def test_tanh_log_prob_integrates_to_one_and_matches_histogram():
    """1-D tanh-Gaussian: the density integrates to 1 on (-1, 1) and matches sampled frequencies."""
    spec = PolicySpec(1, 1, head="tanh", tanh_eps=1e-7)
    mean, log_std = jnp.array([[0.3]]), jnp.array([[np.log(0.8)]])
    grid = np.linspace(-1 + 1e-6, 1 - 1e-6, 400_001)
    dens = np.exp(np.asarray(log_prob(spec, mean, log_std, jnp.asarray(grid)[:, None])))
    assert np.trapezoid(dens, grid) == pytest.approx(1.0, abs=2e-3)
    samples = np.tanh(0.3 + 0.8 * np.random.default_rng(0).normal(size=400_000))
    hist, edges = np.histogram(samples, bins=40, range=(-0.95, 0.95), density=False)
    centres = 0.5 * (edges[1:] + edges[:-1])
    width = edges[1] - edges[0]
    pdf = np.exp(np.asarray(log_prob(spec, mean, log_std, jnp.asarray(centres)[:, None])))
    np.testing.assert_allclose(hist / len(samples) / width, pdf, rtol=0.05, atol=5e-3)


def test_tanh_head_clips_bound_actions_by_eps():
    spec = PolicySpec(1, 1, head="tanh", tanh_eps=1e-2)
    m, s = jnp.zeros((1, 1)), jnp.zeros((1, 1))
    at_bound = log_prob(spec, m, s, jnp.ones((1, 1)))
    inside = log_prob(spec, m, s, jnp.full((1, 1), 1 - 1e-2))
    assert np.isfinite(float(at_bound[0])) and float(at_bound[0]) == pytest.approx(float(inside[0]))


def test_gauss_head_log_prob_is_plain_gaussian():
    spec = PolicySpec(1, 2, head="gauss")
    m, s, a = jnp.zeros((1, 2)), jnp.zeros((1, 2)), jnp.ones((1, 2))
    assert float(log_prob(spec, m, s, a)[0]) == pytest.approx(float(gaussian_log_prob(m, s, a)[0]))


@pytest.mark.parametrize("head", ["tanh", "gauss"])
def test_deterministic_action_in_env_bounds_and_normalisation(head):
    spec = PolicySpec(3, 2, hidden=(8,), head=head)
    low, high = np.array([-3.0, 0.0]), np.array([3.0, 1.0])
    params = init_policy(
        jax.random.PRNGKey(0),
        spec,
        obs_mean=np.ones(3),
        obs_std=2 * np.ones(3),
        action_low=low,
        action_high=high,
    )
    obs = 100.0 * jax.random.normal(jax.random.PRNGKey(1), (64, 3))
    a = np.asarray(act(spec, params, obs))
    assert (a >= low - 1e-6).all() and (a <= high + 1e-6).all()
    # state normalisation is applied inside the policy: (obs - 1) / 2
    raw = spec.network.apply({"params": params["net"]}, (obs - 1.0) / 2.0)
    np.testing.assert_allclose(distribution(spec, params, obs)[0], raw[:, :2], rtol=1e-5)
    x = jnp.array([[-3.0, 0.5]])
    np.testing.assert_allclose(to_env_action(params, normalize_action(params, x)), x, atol=1e-6)


def test_a_log_std_vector_is_one_learned_value_per_action_dimension():
    spec = PolicySpec(4, 3, hidden=(8,), head="tanh", log_std="vector")
    params = init_policy(jax.random.PRNGKey(0), spec)
    assert params["net"]["log_std"].shape == (3,)
    params["net"]["log_std"] = jnp.array([-1.0, 0.5, 9.0])  # the last beyond the clamp
    obs = jax.random.normal(jax.random.PRNGKey(1), (5, 4))
    mean, log_std = distribution(spec, params, obs)
    assert mean.shape == log_std.shape == (5, 3)
    np.testing.assert_allclose(log_std, np.tile([-1.0, 0.5, spec.log_std_max], (5, 1)))

    def nll(net):
        m, ls = distribution(spec, {**params, "net": net}, obs)
        return -log_prob(spec, m, ls, jnp.zeros_like(m)).mean()

    grads = jax.grad(nll)(params["net"])
    assert np.all(np.asarray(grads["log_std"])[:2] != 0)  # trained like the layers
    assert np.asarray(grads["log_std"])[2] == 0  # clamped: no gradient, as the state head
    with pytest.raises(ValueError, match="log_std"):
        PolicySpec(4, 3, log_std="sometimes")
