"""TD3: twin delayed deep deterministic policy gradient (Fujimoto, van Hoof, Meger 2018).

Why TD3 beside SAC: on this 2-core machine compute, not samples, bounds an expert's time to
result. A TD3 update costs about 60% of a SAC update (the actor and the targets update every
``policy_delay`` critic steps, and the actor's gradient uses one critic), and TD3 is as strong as
SAC on MuJoCo locomotion (Hopper ~3500 after 1M steps in both papers). The defaults are the
authors' repository's (256x256, lr 3e-4, batch 256, tau 0.005, target noise 0.2 clipped at 0.5,
delay 2, exploration noise 0.1).

The actor is poil's tanh policy network: the deterministic action is tanh(mean) (the log-std
half of its output is left at its initial values, so an exported TD3 actor is meant for
``--actions mean``). Per critic update, on a batch (s, a, r, s', terminated):

    a' = clip(tanh(mu_targ(s')) + clip(N(0, sigma^2), -c, c), -1, 1)
    y  = r + gamma (1 - terminated) min_i Qtarg_i(s', a')
    L_Q = sum_i mean (Q_i(s, a) - y)^2
and every ``policy_delay``-th update:
    L_mu = -mean Q_1(s, tanh(mu(s)));  targets <- (1 - tau) targets + tau online.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import optax
from flax import struct

from poil.nets.critics import (
    CriticConfig,
    first_critic,
    init_critics,
    min_q,
    q_value,
    td_target,
    twin_td_step,
)
from poil.nets.optim import ADAM, adam_step, soft_update, target_copy
from poil.nets.policy import distribution, init_policy, to_env_action
from poil.types import Batch, DataStats, Metrics


@dataclass(frozen=True)
class Config(CriticConfig):
    target_noise: float = 0.2
    noise_clip: float = 0.5
    policy_delay: int = 2
    explore_noise: float = 0.1
    """Std of the Gaussian exploration noise, in normalised action units."""


@struct.dataclass
class Hparams:
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4


@struct.dataclass
class State:
    actor: dict
    target_actor: dict
    critic: dict  # twin critics stacked on a leading axis of 2
    target_critic: dict
    actor_opt: optax.OptState
    critic_opt: optax.OptState
    key: jax.Array
    step: jnp.ndarray


def init(key: jax.Array, cfg: Config, hp: Hparams, stats: DataStats) -> State:
    k_actor, k_critic, k_state = jax.random.split(key, 3)
    actor = init_policy(k_actor, cfg.policy, **stats.policy_kwargs())
    critic, target_critic, critic_opt = init_critics(cfg, k_critic)
    return State(
        actor,
        target_copy(actor),
        critic,
        target_critic,
        ADAM.init(actor["net"]),
        critic_opt,
        k_state,
        jnp.zeros((), jnp.int32),
    )


def deterministic_action(cfg: Config, actor: dict, obs: jnp.ndarray) -> jnp.ndarray:
    """tanh(mu(s)), the normalised action in [-1, 1]."""
    return jnp.tanh(distribution(cfg.policy, actor, obs)[0])


def explore(cfg: Config, actor: dict, obs: jnp.ndarray, key: jax.Array) -> jnp.ndarray:
    """Environment action tanh(mu(s)) + N(0, explore_noise^2), clipped to the bounds."""
    a = deterministic_action(cfg, actor, obs)
    a = jnp.clip(a + cfg.explore_noise * jax.random.normal(key, a.shape), -1.0, 1.0)
    return to_env_action(actor, a)


def update(cfg: Config, state: State, batch: Batch, hp: Hparams) -> tuple[State, Metrics]:
    key, k_noise = jax.random.split(state.key)
    obs, next_obs, action = batch["observations"], batch["next_observations"], batch["actions"]

    noise = cfg.target_noise * jax.random.normal(k_noise, action.shape)
    noise = jnp.clip(noise, -cfg.noise_clip, cfg.noise_clip)
    next_action = jnp.clip(
        deterministic_action(cfg, state.target_actor, next_obs) + noise, -1.0, 1.0
    )
    next_q = min_q(cfg.critic, state.target_critic, next_obs, next_action)
    target = td_target(next_q, batch["terminations"], cfg.gamma, batch["rewards"])
    critic, critic_opt, q_loss, q_mean = twin_td_step(
        cfg.critic, state.critic, state.critic_opt, hp.critic_lr, obs, action, target
    )

    def actor_update(args):
        actor, target_actor, target_critic, actor_opt = args
        q1 = first_critic(critic)

        def actor_loss(net):
            a = deterministic_action(cfg, {**actor, "net": net}, obs)
            return -jnp.mean(q_value(cfg.critic, q1, obs, a))

        pi_loss, grads = jax.value_and_grad(actor_loss)(actor["net"])
        net, actor_opt = adam_step(actor["net"], grads, actor_opt, hp.actor_lr)
        actor = {**actor, "net": net}
        return (
            actor,
            soft_update(target_actor, actor, cfg.tau),
            soft_update(target_critic, critic, cfg.tau),
            actor_opt,
        ), pi_loss

    def skip(args):
        return args, jnp.full((), jnp.nan, jnp.float32)

    (actor, target_actor, target_critic, actor_opt), pi_loss = jax.lax.cond(
        state.step % cfg.policy_delay == cfg.policy_delay - 1,
        actor_update,
        skip,
        (state.actor, state.target_actor, state.target_critic, state.actor_opt),
    )
    new = State(
        actor,
        target_actor,
        critic,
        target_critic,
        actor_opt,
        critic_opt,
        key,
        state.step + 1,
    )
    # The actor loss is NaN on the skipped steps: summaries average it with nanmean.
    return new, {"critic_loss": q_loss, "actor_loss": pi_loss, "q_mean": q_mean}
