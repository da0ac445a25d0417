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


def simpo_loss(lp_e, lp_a, *, beta, margin, dims: int) -> jnp.ndarray:
    """SimPO: -log sigma(beta (lp_E - lp_A) / d - margin), d = action dimensions ("length")."""
    return -jnp.mean(jax.nn.log_sigmoid(beta * (lp_e - lp_a) / dims - margin))


def slic_hf_loss(lp_e, lp_a, *, margin, lam) -> jnp.ndarray:
    """SLiC-HF: max(0, margin - lp_E + lp_A) + lam * (-lp_E)."""
    return jnp.mean(jax.nn.relu(margin - lp_e + lp_a)) + lam * nll_loss(lp_e)


def rrhf_loss(lp_e, lp_a, *, lam, dims: int) -> jnp.ndarray:
    """RRHF with one negative: max(0, lp_A / d - lp_E / d) + lam * (-lp_E)."""
    return jnp.mean(jax.nn.relu((lp_a - lp_e) / dims)) + lam * nll_loss(lp_e)


def orpo_loss(lp_e, log_odds_e, log_odds_a, *, lam) -> jnp.ndarray:
    """ORPO: -lp_E + lam * (-log sigma(log odds(a_E) - log odds(a)))."""
    return nll_loss(lp_e) - lam * jnp.mean(jax.nn.log_sigmoid(log_odds_e - log_odds_a))


def dpo_loss(lp_e, lp_a, ref_e, ref_a, *, beta, lam) -> jnp.ndarray:
    """DPO: -log sigma(beta ((lp_E - ref_E) - (lp_A - ref_A))) + lam * (-lp_E)."""
    logits = beta * ((lp_e - ref_e) - (lp_a - ref_a))
    return -jnp.mean(jax.nn.log_sigmoid(logits)) + lam * nll_loss(lp_e)


def iq_chi2_loss(q_expert, v_current, target) -> jnp.ndarray:
    """IQ-Learn offline critic loss on expert rows (``value_expert`` + chi^2, alpha_chi = 0.5):
    -mean r_hat + mean (V(s) - y) + 1 / (4 * 0.5) * mean r_hat^2, with r_hat = Q(s, a_E) - y."""
    r_hat = q_expert - target
    return -jnp.mean(r_hat) + jnp.mean(v_current - target) + 0.5 * jnp.mean(r_hat**2)
