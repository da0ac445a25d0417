"""IQ-Learn, offline, continuous SAC form (Garg et al., NeurIPS 2021; ``Div99/IQ-Learn``,
``iq.py::iq_loss`` with ``method.loss=value_expert method.chi=True`` and ``offline=True``).

Only expert rows exist offline. With a soft Q critic (a single Q, as the MuJoCo configs use), its
EMA target Qbar, a fixed temperature alpha and a~ ~ pi(.|s) (one sample):

    V(s)  = Q(s, a~) - alpha log pi(a~|s);   V'(s') = Qbar(s', a~') - alpha log pi(a~'|s')
    y = (1 - done) gamma V'(s');   r_hat = Q(s, a_E) - y
    L_Q  = -mean r_hat + mean (V(s) - y) + 1 / (4 * 0.5) * mean r_hat^2     (chi^2 on expert rows)
    L_pi = mean (alpha log pi(a~|s) - Q(s, a~))                               (on expert states)

The official code has no offline MuJoCo recipe, and this expert-only chi^2 form is known to
diverge (IQ-Learn issues 11, 13): the implied rewards blow up. Stabiliser, on by default and
switchable (``q_bound``): the official ``method.tanh`` option, Q = tanh(raw) / (1 - gamma), which
bounds Q to the range any reward in [-1, 1] could give. Temperature 1e-2 (``init_temp``), actor lr
3e-5 and critic lr 3e-4 (the MuJoCo scripts), gamma 0.99, tau 0.005.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
from flax import struct

from poil.algos.base import TRANSITION_FIELDS, Algorithm, hparams_struct
from poil.algos.params import IQLearnParams, QBound
from poil.losses import iq_chi2_loss
from poil.nets.critics import CriticConfig, critic_step, init_critics, q_value, td_target
from poil.nets.optim import ADAM, adam_step, soft_update
from poil.nets.policy import (
    distribution,
    init_policy,
    latent_log_prob,
    latent_to_action,
    normalize_action,
    normalize_obs,
    sample_latent,
)
from poil.types import Batch, DataStats, Metrics


@dataclass(frozen=True)
class Config(CriticConfig):
    q_bound: QBound = IQLearnParams.default("q_bound")
    """'tanh': Q = tanh(raw) / (1 - gamma) (official method.tanh); 'none': unbounded, as coded."""


Hparams = hparams_struct(IQLearnParams)


@struct.dataclass
class State:
    policy: dict
    critic: dict
    target_critic: dict
    policy_opt: object
    critic_opt: object
    key: jax.Array
    step: jnp.ndarray


def init(key: jax.Array, cfg: Config, hp: Hparams, stats: DataStats) -> State:
    k_pi, k_q, k_state = jax.random.split(key, 3)
    policy = init_policy(k_pi, cfg.policy, **stats.policy_kwargs())
    critic, target, critic_opt = init_critics(cfg, k_q, twin=False)
    return State(
        policy,
        critic,
        target,
        ADAM.init(policy["net"]),
        critic_opt,
        k_state,
        jnp.zeros((), jnp.int32),
    )


def bounded_q(cfg: Config, critic: dict, norm_obs: jnp.ndarray, action: jnp.ndarray) -> jnp.ndarray:
    """Q(s, a), bounded by tanh(raw) / (1 - gamma) unless ``q_bound`` is 'none'."""
    raw = q_value(cfg.critic, critic, norm_obs, action)
    return jnp.tanh(raw) / (1.0 - cfg.gamma) if cfg.q_bound == "tanh" else raw


def _policy_sample(cfg: Config, params: dict, obs: jnp.ndarray, key: jax.Array):
    mean, log_std = distribution(cfg.policy, params, obs)
    u = sample_latent(mean, log_std, key)
    return latent_to_action(cfg.policy, u), latent_log_prob(cfg.policy, mean, log_std, u)


def update(cfg: Config, state: State, batch: Batch, hp: Hparams) -> tuple[State, Metrics]:
    key, k_cur, k_next, k_pi = jax.random.split(state.key, 4)
    pol = state.policy
    obs, next_obs = batch["observations"], batch["next_observations"]
    # The critic sees states normalised like the policy's.
    norm = normalize_obs(pol, obs)
    norm_next = normalize_obs(pol, next_obs)
    expert = normalize_action(pol, batch["actions"])
    a_cur, logp_cur = jax.lax.stop_gradient(_policy_sample(cfg, pol, obs, k_cur))
    a_next, logp_next = jax.lax.stop_gradient(_policy_sample(cfg, pol, next_obs, k_next))
    v_next = bounded_q(cfg, state.target_critic, norm_next, a_next) - hp.temperature * logp_next
    y = td_target(v_next, batch["terminations"], cfg.gamma)

    def critic_loss(critic):
        q_e = bounded_q(cfg, critic, norm, expert)
        v = bounded_q(cfg, critic, norm, a_cur) - hp.temperature * logp_cur
        return iq_chi2_loss(q_e, v, y), q_e - y

    critic, critic_opt, q_loss, r_hat = critic_step(
        critic_loss, state.critic, state.critic_opt, hp.lr
    )

    def actor_loss(net):
        action, logp = _policy_sample(cfg, {**pol, "net": net}, obs, k_pi)
        return jnp.mean(hp.temperature * logp - bounded_q(cfg, critic, norm, action)), logp

    (pi_loss, logp), pi_grads = jax.value_and_grad(actor_loss, has_aux=True)(pol["net"])
    net, policy_opt = adam_step(pol["net"], pi_grads, state.policy_opt, hp.actor_lr)
    target = soft_update(state.target_critic, critic, cfg.tau)
    new = State({**pol, "net": net}, critic, target, policy_opt, critic_opt, key, state.step + 1)
    return new, {
        "loss": pi_loss,
        "critic_loss": q_loss,
        "implied_reward": jnp.mean(r_hat),
        "q_expert": jnp.mean(r_hat + y),
        "entropy": -jnp.mean(logp),
    }


def policy_params(state: State) -> dict:
    return state.policy


SUMMARY = "IQ-Learn offline (value_expert + chi^2 on expert rows, SAC actor, bounded Q)"
ALGORITHM = Algorithm.of(
    __name__, "iq_learn", SUMMARY, batch_fields=TRANSITION_FIELDS, scores_expert_actions=False
)
