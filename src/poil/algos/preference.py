"""Reference-free preference losses from LLM alignment, adapted to imitation as POIL is.

Prompt -> state s; chosen response -> expert action a_E; rejected response -> a policy sample
a ~ pi(.|s) (reparameterised, as in POIL: ``negative`` and ``negative_grad`` work the same);
a response's log-probability -> log pi(a|s), summed over action dimensions. Where a method
normalises by length, the analogue used here is the number of action dimensions d (the
per-dimension average, as the per-token average). ``lp_E``/``lp_A`` below are log pi(a_E|s) and
log pi(a|s); each method's original form is in the paper cited beside it.

* ``simpo`` (Meng et al. 2024): -log sigma(beta (lp_E - lp_A) / d - margin).
  Negative: the policy sample (mu(s) with ``negative="mean"``) through lp_A, its gradient as
  ``negative_grad`` sets; reference model: none.
* ``slic_hf`` (Zhao et al. 2023, reference-free calibration form):
  max(0, margin - lp_E + lp_A) + lam * (-lp_E).
  Negative: as SimPO's (lp_A, per ``negative`` and ``negative_grad``); reference model: none.
* ``rrhf`` (Yuan et al. 2023), one negative: max(0, lp_A / d - lp_E / d) + lam * (-lp_E).
  Negative: as SimPO's (lp_A, per ``negative`` and ``negative_grad``); reference model: none.
* ``orpo`` (Hong et al. 2024): -lp_E + lam * (-log sigma(log odds(a_E) - log odds(a))).
  Odds need a probability, and a density is not one (log pi(a|s) is often > 0). The bounded
  surrogate used here is the probability of a box of half-width ``box_halfwidth`` (in the
  normalised action space) around the action, per dimension under the policy's Gaussian (in
  latent space for the tanh head), averaged over dimensions in log space as ORPO averages over
  tokens: log p = mean_d log P(|x_d - a_d| < h). It lies in (0, 1), so the odds are defined.
  Negative: the odds of a = head(u), u the policy sample (mu(s) with ``negative="mean"``);
  ``detach`` stops the gradient through u, ``stop`` changes nothing (it stops lp_A, which the
  loss does not use); reference model: none.
* ``dpo`` (Rafailov et al. 2023) with a frozen reference, to test POIL's "no reference model"
  claim, SPIN-like: for the first ``ref_steps`` updates the policy is trained by BC; then it is
  frozen as pi_ref and the loss becomes
  -log sigma(beta ((lp_E - lp_E^ref) - (lp_A - lp_A^ref))) + lam * (-lp_E).
  Negative: the policy sample u, scored by pi (lp_A, per ``negative_grad``) and by pi_ref
  (lp_A^ref: pi_ref's mean and log-std under stop-gradient, u's path kept unless detached).
  Reference model: yes, this run's own policy after ``ref_steps`` updates of -lp_E, which is
  BC's loss on the run's head, ``tanh_eps``, log-std and learning rate, so the reference of a
  reading's DPO is trained under that reading (the optimiser state carries on into DPO).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import jax
import jax.numpy as jnp
from flax import struct
from jax.scipy.special import log_ndtr

from poil.algos.base import (
    Algorithm,
    PolicyState,
    hparams_struct,
    init_policy_state,
    negative_latent_and_log_prob,
    policy_gradient_step,
)
from poil.algos.params import PARAMS, Negative, NegativeGrad
from poil.losses import dpo_loss, nll_loss, orpo_loss, rrhf_loss, simpo_loss, slic_hf_loss
from poil.nets.policy import (
    PolicySpec,
    action_to_latent,
    distribution,
    latent_log_prob,
    latent_to_action,
    normalize_action,
)
from poil.types import Batch, DataStats, Metrics

Kind = Literal["simpo", "slic_hf", "rrhf", "orpo", "dpo"]


@dataclass(frozen=True)
class Config:
    policy: PolicySpec
    kind: Kind = "simpo"
    negative: Negative = PARAMS["simpo"].default("negative")
    negative_grad: NegativeGrad = PARAMS["simpo"].default("negative_grad")
    ref_steps: int = PARAMS["dpo"].default("ref_steps")
    """dpo: BC updates before the policy is frozen as the reference."""
    box_halfwidth: float = PARAMS["orpo"].default("box_halfwidth")
    """orpo: half-width of the box whose probability stands for an action's probability."""


Hparams = hparams_struct(PARAMS["simpo"])
"""The five losses' hyper-parameters (the same names; each algorithm's defaults are its own:
``poil.algos.params``)."""


@struct.dataclass
class RefState:
    """A policy state plus a frozen reference (dpo only; other kinds carry it unused)."""

    policy: PolicyState
    ref_params: dict


def _log_box_prob(mean, log_std, lo, hi):
    """log P(lo < x < hi) for x ~ N(mean, std), per dimension, stable in both tails."""
    std = jnp.exp(log_std)
    a, b = (lo - mean) / std, (hi - mean) / std
    # Use the upper tail where the box lies right of the mean, so neither CDF saturates at 1.
    flip = a > 0
    lo_z, hi_z = jnp.where(flip, -b, a), jnp.where(flip, -a, b)
    upper = log_ndtr(hi_z)
    return upper + jnp.log1p(-jnp.exp(log_ndtr(lo_z) - upper) + 1e-12)


def log_odds(spec: PolicySpec, mean, log_std, action, halfwidth: float):
    """ORPO's log odds of a normalised action under the box-probability surrogate."""
    lo, hi = jnp.clip(action - halfwidth, -1.0, 1.0), jnp.clip(action + halfwidth, -1.0, 1.0)
    if spec.head == "tanh":
        lo, hi = action_to_latent(spec, lo), action_to_latent(spec, hi)
    log_p = jnp.mean(_log_box_prob(mean, log_std, lo, hi), axis=-1)
    return log_p - jnp.log(-jnp.expm1(jnp.minimum(log_p, -1e-6)))


def init(key: jax.Array, cfg: Config, hp: Hparams, stats: DataStats) -> RefState:
    policy = init_policy_state(key, cfg.policy, stats)
    return RefState(policy, policy.params)


def update(cfg: Config, state: RefState, batch: Batch, hp: Hparams) -> tuple[RefState, Metrics]:
    spec = cfg.policy
    d = spec.act_dim
    ref_params = state.ref_params

    def loss_fn(params, key):
        mean, log_std = distribution(spec, params, batch["observations"])
        expert = normalize_action(params, batch["actions"])
        u_expert = action_to_latent(spec, expert)
        u, lp_a = negative_latent_and_log_prob(
            spec, mean, log_std, key, cfg.negative, cfg.negative_grad
        )
        lp_e = latent_log_prob(spec, mean, log_std, u_expert)
        if cfg.kind == "simpo":
            loss = simpo_loss(lp_e, lp_a, beta=hp.beta, margin=hp.margin, dims=d)
        elif cfg.kind == "slic_hf":
            loss = slic_hf_loss(lp_e, lp_a, margin=hp.margin, lam=hp.bc_weight)
        elif cfg.kind == "rrhf":
            loss = rrhf_loss(lp_e, lp_a, lam=hp.bc_weight, dims=d)
        elif cfg.kind == "orpo":
            h = cfg.box_halfwidth
            odds_e = log_odds(spec, mean, log_std, expert, h)
            odds_a = log_odds(spec, mean, log_std, latent_to_action(spec, u), h)
            loss = orpo_loss(lp_e, odds_e, odds_a, lam=hp.bc_weight)
        else:  # dpo
            r_mean, r_log_std = distribution(spec, ref_params, batch["observations"])
            r_mean, r_log_std = jax.lax.stop_gradient((r_mean, r_log_std))
            ref_e = latent_log_prob(spec, r_mean, r_log_std, u_expert)
            ref_a = latent_log_prob(spec, r_mean, r_log_std, u)
            dpo = dpo_loss(lp_e, lp_a, ref_e, ref_a, beta=hp.beta, lam=hp.bc_weight)
            loss = jnp.where(state.policy.step < cfg.ref_steps, nll_loss(lp_e), dpo)
        return loss, {
            "logp_expert": jnp.mean(lp_e),
            "logp_agent": jnp.mean(lp_a),
            "preference_accuracy": jnp.mean(lp_e > lp_a),
            "log_std": jnp.mean(log_std),
        }

    policy, metrics = policy_gradient_step(state.policy, loss_fn, hp.lr)
    if cfg.kind == "dpo":
        # Freeze the BC-pretrained policy as the reference once pretraining ends.
        freeze = policy.step == cfg.ref_steps
        ref_params = jax.tree.map(lambda p, r: jnp.where(freeze, p, r), policy.params, ref_params)
    return RefState(policy, ref_params), metrics


def policy_params(state: RefState) -> dict:
    return state.policy.params


def _algorithm(kind: Kind, loss: str, reference: str = "none") -> Algorithm:
    summary = f"{loss}; negative: a policy sample; reference model: {reference}"
    return Algorithm.of(__name__, kind, summary, config_defaults={"kind": kind})


# Defaults (poil.algos.params): the methods' own papers where they transfer (SimPO
# gamma/beta = 0.5, ORPO lambda 0.1).
SIMPO = _algorithm("simpo", "SimPO: length-normalised margin")
SLIC_HF = _algorithm("slic_hf", "SLiC-HF: log-prob margin hinge + BC")
RRHF = _algorithm("rrhf", "RRHF: normalised log-prob ranking hinge + BC")
ORPO = _algorithm("orpo", "ORPO: BC + odds ratio (box-probability odds)")
DPO = _algorithm("dpo", "DPO", "the policy frozen after BC pretraining")
