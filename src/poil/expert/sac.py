"""Soft Actor-Critic (Haarnoja et al. 2018, with the learned temperature of the 2019 version).

Why SAC: it is the standard, well-understood off-policy method for MuJoCo locomotion, its
actor is exactly poil's tanh-squashed Gaussian policy (so an expert trained here exports with
no conversion), and it is robust to its defaults across tasks, which a user's new task needs.

Per update, on a batch (s, a, r, s', terminated) from the replay buffer:

    a' ~ pi(.|s');  y = r + gamma (1 - terminated) (min_i Qtarg_i(s', a') - alpha log pi(a'|s'))
    L_Q = sum_i mean (Q_i(s, a) - y)^2
    a~ ~ pi(.|s) (reparameterised);  L_pi = mean (alpha log pi(a~|s) - min_i Q_i(s, a~))
    L_alpha = -mean log_alpha (log pi(a~|s) + target_entropy),  target_entropy = -dim(A)
    Qtarg <- (1 - tau) Qtarg + tau Q

Episodes cut by the time limit are bootstrapped through (only true terminations stop it).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import optax
from flax import struct

from poil.nets.critics import CriticConfig, init_critics, min_q, td_target, twin_td_step
from poil.nets.optim import ADAM, adam_step, soft_update
from poil.nets.policy import (
    act,
    distribution,
    init_policy,
    latent_log_prob,
    latent_to_action,
    sample_latent,
)
from poil.types import Batch, DataStats, Metrics


@dataclass(frozen=True)
class Config(CriticConfig):
    target_entropy: float | None = None
    """Default: -dim(A)."""


@struct.dataclass
class Hparams:
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    alpha_lr: float = 3e-4


@struct.dataclass
class State:
    actor: dict
    critic: dict  # twin critics stacked on a leading axis of 2
    target_critic: dict
    log_alpha: jnp.ndarray
    actor_opt: optax.OptState
    critic_opt: optax.OptState
    alpha_opt: optax.OptState
    key: jax.Array
    step: jnp.ndarray


def init(key: jax.Array, cfg: Config, hp: Hparams, stats: DataStats) -> State:
    k_actor, k_critic, k_state = jax.random.split(key, 3)
    actor = init_policy(k_actor, cfg.policy, **stats.policy_kwargs())
    critic, target, critic_opt = init_critics(cfg, k_critic)
    log_alpha = jnp.zeros(())
    return State(
        actor,
        critic,
        target,
        log_alpha,
        ADAM.init(actor["net"]),
        critic_opt,
        ADAM.init(log_alpha),
        k_state,
        jnp.zeros((), jnp.int32),
    )


def explore(cfg: Config, actor: dict, obs: jnp.ndarray, key: jax.Array) -> jnp.ndarray:
    """Environment action sampled from the policy."""
    return act(cfg.policy, actor, obs, key, deterministic=False)


def _sample(cfg: Config, actor: dict, obs: jnp.ndarray, key: jax.Array):
    mean, log_std = distribution(cfg.policy, actor, obs)
    u = sample_latent(mean, log_std, key)
    return latent_to_action(cfg.policy, u), latent_log_prob(cfg.policy, mean, log_std, u)


def update(cfg: Config, state: State, batch: Batch, hp: Hparams) -> tuple[State, Metrics]:
    key, k_next, k_pi = jax.random.split(state.key, 3)
    obs, next_obs = batch["observations"], batch["next_observations"]
    # The critics see raw observations and actions already normalised to [-1, 1] (the buffer
    # stores policy actions).
    action = batch["actions"]
    alpha = jnp.exp(state.log_alpha)
    target_entropy = (
        -float(cfg.policy.act_dim) if cfg.target_entropy is None else cfg.target_entropy
    )

    next_action, next_logp = _sample(cfg, state.actor, next_obs, k_next)
    next_q = min_q(cfg.critic, state.target_critic, next_obs, next_action)
    next_v = next_q - alpha * next_logp
    target = td_target(next_v, batch["terminations"], cfg.gamma, batch["rewards"])
    critic, critic_opt, q_loss, q_mean = twin_td_step(
        cfg.critic, state.critic, state.critic_opt, hp.critic_lr, obs, action, target
    )

    def actor_loss(net):
        new_action, logp = _sample(cfg, {**state.actor, "net": net}, obs, k_pi)
        return jnp.mean(alpha * logp - min_q(cfg.critic, critic, obs, new_action)), logp

    (pi_loss, logp), pi_grads = jax.value_and_grad(actor_loss, has_aux=True)(state.actor["net"])
    net, actor_opt = adam_step(state.actor["net"], pi_grads, state.actor_opt, hp.actor_lr)

    entropy_gap = jax.lax.stop_gradient(jnp.mean(logp) + target_entropy)
    alpha_grad = -entropy_gap  # d/d log_alpha of -log_alpha * (logp + target_entropy)
    log_alpha, alpha_opt = adam_step(state.log_alpha, alpha_grad, state.alpha_opt, hp.alpha_lr)

    target_critic = soft_update(state.target_critic, critic, cfg.tau)
    new = State(
        {**state.actor, "net": net},
        critic,
        target_critic,
        log_alpha,
        actor_opt,
        critic_opt,
        alpha_opt,
        key,
        state.step + 1,
    )
    metrics = {
        "critic_loss": q_loss,
        "actor_loss": pi_loss,
        "q_mean": q_mean,
        "alpha": alpha,
        "entropy": -jnp.mean(logp),
    }
    return new, metrics
