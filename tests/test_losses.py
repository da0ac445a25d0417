"""Loss values against hand-computed numbers."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

from poil.losses import nll_loss, poil_loss


def log_sigmoid(x: float) -> float:
    return -math.log1p(math.exp(-x))


def test_poil_loss_matches_hand_computation():
    le, la = jnp.array([1.0, -2.0]), jnp.array([0.5, 1.0])
    beta, lam = 0.2, 0.7
    expected = np.mean(
        [
            -log_sigmoid(beta * (1.0 - 0.5)) + lam * -1.0,
            -log_sigmoid(beta * (-2.0 - 1.0)) + lam * 2.0,
        ]
    )
    got = poil_loss(le, la, beta=beta, lam=lam)
    assert float(got) == pytest.approx(expected, rel=1e-6)


def test_poil_loss_without_sigmoid_is_linear():
    le, la = jnp.array([1.0, -2.0]), jnp.array([0.5, 1.0])
    got = poil_loss(le, la, beta=0.5, lam=0.0, sigmoid=False)
    assert float(got) == pytest.approx(np.mean([-0.5 * 0.5, -0.5 * -3.0]), rel=1e-6)


def test_poil_loss_at_equal_logps_is_log2():
    x = jnp.zeros(5)
    assert float(poil_loss(x, x, beta=1.0, lam=0.0)) == pytest.approx(math.log(2.0), rel=1e-6)


def test_nll_loss():
    assert float(nll_loss(jnp.array([-1.0, -3.0]))) == pytest.approx(2.0)
