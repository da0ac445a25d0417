"""Loss functions as pure functions of log-probabilities (batch means)."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def poil_loss(
    logp_expert: jnp.ndarray,
    logp_agent: jnp.ndarray,
    *,
    beta: float | jnp.ndarray,
    lam: float | jnp.ndarray,
    sigmoid: bool = True,
) -> jnp.ndarray:
    """POIL's augmented loss (paper Eq. 3 + Eq. 5), or the linear ablation (Eq. 6) without sigmoid.

    L = mean[ -log sigma(beta (log pi(a_E|s) - log pi(a|s))) + lam * (-log pi(a_E|s)) ]
    and, with ``sigmoid=False``, the preference term becomes -beta (log pi(a_E|s) - log pi(a|s)).
    """
    margin = logp_expert - logp_agent
    preference = -jax.nn.log_sigmoid(beta * margin) if sigmoid else -beta * margin
    return jnp.mean(preference - lam * logp_expert)


def nll_loss(logp_expert: jnp.ndarray) -> jnp.ndarray:
    """Behaviour cloning: the negative log-likelihood of expert actions (paper Eq. 4)."""
    return -jnp.mean(logp_expert)
