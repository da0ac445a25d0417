"""Behaviour cloning on the same policy as POIL. None of the three has a preference negative
or a reference model.

* ``bc``: Gaussian negative log-likelihood, -log pi(a_E|s) (paper Eq. 4; POIL's lambda term alone).
* ``bc_mse``: mean squared error between the deterministic action and a_E. For the tanh head the
  deterministic action is tanh(mu(s)); for the gauss head it is mu(s) itself (the environment
  clips), so that the gradient does not vanish where the expert sits at a bound.
* ``bc_ent``: -log pi(a_E|s) - alpha * H(pi(.|s)), with the entropy estimated by -log pi(a|s) of
  one reparameterised sample (exact in expectation for both heads). A reviewer argued that POIL
  amounts to BC plus entropy regularisation: with a reparameterised negative, POIL's gradient
  through log pi(a|s) is an entropy gradient scaled by the sigmoid weight (the reparameterised
  sample's pathwise gradient of -log pi(a|s) is the entropy's), so this is the baseline that
  tests it. Negative: none (its one sample estimates the entropy, always reparameterised, so
  ``negative`` and ``negative_grad`` do not apply); reference model: none.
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
    policy_gradient_step,
)
from poil.algos.params import BCEntropyParams, BCParams
from poil.losses import nll_loss
from poil.nets.policy import (
    PolicySpec,
    distribution,
    latent_log_prob,
    log_prob,
    normalize_action,
    sample_latent,
)
from poil.types import Batch, DataStats, Metrics


@dataclass(frozen=True)
class Config:
    policy: PolicySpec


Hparams = hparams_struct(BCParams)
EntropyHparams = hparams_struct(BCEntropyParams, "EntropyHparams")


def init(key: jax.Array, cfg: Config, hp: Hparams, stats: DataStats) -> PolicyState:
    return init_policy_state(key, cfg.policy, stats)


def update_nll(
    cfg: Config, state: PolicyState, batch: Batch, hp: Hparams
) -> tuple[PolicyState, Metrics]:
    def loss_fn(params, key):
        mean, log_std = distribution(cfg.policy, params, batch["observations"])
        logp = log_prob(cfg.policy, mean, log_std, normalize_action(params, batch["actions"]))
        return nll_loss(logp), {"logp_expert": jnp.mean(logp), "log_std": jnp.mean(log_std)}

    return policy_gradient_step(state, loss_fn, hp.lr)


def update_mse(
    cfg: Config, state: PolicyState, batch: Batch, hp: Hparams
) -> tuple[PolicyState, Metrics]:
    def loss_fn(params, key):
        mean, _ = distribution(cfg.policy, params, batch["observations"])
        action = jnp.tanh(mean) if cfg.policy.head == "tanh" else mean
        target = normalize_action(params, batch["actions"])
        return jnp.mean(jnp.sum((action - target) ** 2, axis=-1)), {}

    return policy_gradient_step(state, loss_fn, hp.lr)


def update_entropy(
    cfg: Config, state: PolicyState, batch: Batch, hp: EntropyHparams
) -> tuple[PolicyState, Metrics]:
    def loss_fn(params, key):
        mean, log_std = distribution(cfg.policy, params, batch["observations"])
        logp = log_prob(cfg.policy, mean, log_std, normalize_action(params, batch["actions"]))
        entropy = -jnp.mean(
            latent_log_prob(cfg.policy, mean, log_std, sample_latent(mean, log_std, key))
        )
        loss = nll_loss(logp) - hp.entropy_weight * entropy
        return loss, {
            "logp_expert": jnp.mean(logp),
            "entropy": entropy,
            "log_std": jnp.mean(log_std),
        }

    return policy_gradient_step(state, loss_fn, hp.lr)


BC = Algorithm.of(
    __name__, "bc", "behaviour cloning, Gaussian negative log-likelihood (Eq. 4)", update=update_nll
)
BC_MSE = Algorithm.of(
    __name__,
    "bc_mse",
    "behaviour cloning, mean squared error of the deterministic action",
    update=update_mse,
    scores_expert_actions=False,
)
BC_ENT = Algorithm.of(
    __name__,
    "bc_ent",
    "behaviour cloning with an entropy bonus, no negative (tests 'POIL = BC + entropy')",
    hparams_cls=EntropyHparams,
    update=update_entropy,
)
