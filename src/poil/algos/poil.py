"""POIL: Preference Optimization for Imitation Learning (Liu et al., ACML 2025), Eq. 3 and 5.

For expert pairs (s, a_E) and an agent action a ~ pi(.|s) drawn from the current policy:

    L = -log sigma(beta (log pi(a_E|s) - log pi(a|s))) + lambda * (-log pi(a_E|s))

No reference model (Section 3): the negative is the current policy's own sample.

Switches for the paper's ablations (Section 4.3.1):
* ``sigmoid=False``: the linear loss of Eq. 6, -beta (log pi(a_E|s) - log pi(a|s)).
* ``negative="mean"``: the negative is the policy's mean mu(s) ("w/o stochastic").
* ``negative_grad``: the paper does not say whether gradients flow through the sampled negative.
  ``"reparam"`` (default) keeps the pathwise gradient of a = mu + sigma * noise, the way a
  reparameterised sample is normally used (SAC-style code, SPIN's self-generated responses are
  scored by the same differentiable model); its gradient then contains the entropy-gradient term
  that Section 4.3.1's discussion turns on. ``"detach"`` stops it: with a linear loss the negative
  then contributes only zero-mean noise (score-function identity); with the sigmoid each pair's
  weight grows with log pi(a|s), which on the tanh head makes the push on the mean point inwards
  (docs/REPORT.md, "The weighting or the negative?"); both are kept so the difference is
  measured. ``"stop"`` (beyond the paper) stops the gradient of log pi(a|s) altogether, so
  POIL's gradient is BC's weighted per pair by beta * sigma(-beta m), m the margin: it separates
  what POIL's weighting does from what pushing the negative down does.

Why ``gauss`` is the default head: under the tanh head an expert action dimension exactly at +-1
makes log pi(a_E|s) a matter of eps, and the sampled negative's tanh correction pulls the mean
inwards, which breaks POIL far more than BC; with the gauss head POIL drives the log-std to its
upper clamp (the preference margin grows as the policy widens) while the mean still fits the
expert, and the deterministic action uses the mean. The measurements behind this, and the other
readings of the paper: ``docs/REPORT.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp

from poil.algos.base import (
    Algorithm,
    PolicyState,
    hparams_struct,
    init_policy_state,
    negative_latent_and_log_prob,
    policy_gradient_step,
)
from poil.algos.params import Negative, NegativeGrad, POILParams
from poil.losses import poil_loss
from poil.nets.policy import PolicySpec, distribution, log_prob, normalize_action
from poil.types import Batch, DataStats, Metrics


@dataclass(frozen=True)
class Config:
    policy: PolicySpec
    sigmoid: bool = POILParams.default("sigmoid")
    negative: Negative = POILParams.default("negative")
    negative_grad: NegativeGrad = POILParams.default("negative_grad")


Hparams = hparams_struct(POILParams)


def init(key: jax.Array, cfg: Config, hp: Hparams, stats: DataStats) -> PolicyState:
    return init_policy_state(key, cfg.policy, stats)


def log_probs(
    cfg: Config, params, batch: Batch, key: jax.Array
) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """(log pi(a_E|s), log pi(a|s) of the negative, log_std) for a batch."""
    spec = cfg.policy
    mean, log_std = distribution(spec, params, batch["observations"])
    logp_expert = log_prob(spec, mean, log_std, normalize_action(params, batch["actions"]))
    _, logp_agent = negative_latent_and_log_prob(
        spec, mean, log_std, key, cfg.negative, cfg.negative_grad
    )
    return logp_expert, logp_agent, log_std


def update(
    cfg: Config, state: PolicyState, batch: Batch, hp: Hparams
) -> tuple[PolicyState, Metrics]:
    def loss_fn(params, key):
        logp_expert, logp_agent, log_std = log_probs(cfg, params, batch, key)
        loss = poil_loss(
            logp_expert, logp_agent, beta=hp.beta, lam=hp.bc_weight, sigmoid=cfg.sigmoid
        )
        margin = logp_expert - logp_agent
        return loss, {
            "logp_expert": jnp.mean(logp_expert),
            "logp_agent": jnp.mean(logp_agent),
            "preference_accuracy": jnp.mean(margin > 0),
            "log_std": jnp.mean(log_std),
        }

    return policy_gradient_step(state, loss_fn, hp.lr)


ALGORITHM = Algorithm.of(
    __name__, "poil", "POIL, preference optimisation against the policy's own samples (Eq. 3 + 5)"
)
