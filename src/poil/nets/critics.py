"""Q critics shared by the actor-critic methods (IQ-Learn, SAC, TD3): one network Q(s, a) or twin
networks stacked on a leading axis of 2, their target copies and their update.

    clipped double Q:  min_i Qtarg_i(s', a')                  (Fujimoto et al. 2018)
    TD target:         y = r + gamma (1 - terminated) V(s')    (no gradient through y)
    twin TD loss:      L_Q = sum_i mean (Q_i(s, a) - y)^2
    targets:           Qtarg <- (1 - tau) Qtarg + tau Q       (``poil.nets.optim.soft_update``)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp

from poil.nets.mlp import MLP, init_stacked
from poil.nets.optim import ADAM, adam_step, target_copy
from poil.nets.policy import PolicySpec


@dataclass(frozen=True)
class CriticConfig:
    """The static fields an actor-critic method's ``Config`` starts with (it subclasses this and
    adds its own): the policy, the critics' hidden widths, the discount gamma and the targets'
    Polyak rate tau."""

    policy: PolicySpec
    critic_hidden: tuple[int, ...] = (256, 256)
    gamma: float = 0.99
    tau: float = 0.005

    @property
    def critic(self) -> MLP:
        """The network of one critic: (s, a) concatenated -> a scalar."""
        return MLP((*self.critic_hidden, 1))


def init_critics(cfg: CriticConfig, key: jax.Array, twin: bool = True) -> tuple[Any, Any, Any]:
    """(parameters, target copy, Adam state) of twin critics (stacked) or of a single one."""
    in_dim = cfg.policy.obs_dim + cfg.policy.act_dim
    if twin:
        params = init_stacked(cfg.critic, key, in_dim)
    else:
        params = cfg.critic.init(key, jnp.zeros((1, in_dim)))["params"]
    return params, target_copy(params), ADAM.init(params)


def q_value(net: MLP, params: Any, obs: jnp.ndarray, action: jnp.ndarray) -> jnp.ndarray:
    """(B,) Q(s, a) of one critic."""
    return net.apply({"params": params}, jnp.concatenate([obs, action], axis=-1))[..., 0]


def twin_q_values(net: MLP, params: Any, obs: jnp.ndarray, action: jnp.ndarray) -> jnp.ndarray:
    """(2, B) Q-values of both stacked critics."""
    return jax.vmap(lambda p: q_value(net, p, obs, action))(params)


def first_critic(params: Any) -> Any:
    """The parameters of Q_1 out of the stacked twins."""
    return jax.tree.map(lambda p: p[0], params)


def min_q(net: MLP, params: Any, obs: jnp.ndarray, action: jnp.ndarray) -> jnp.ndarray:
    """(B,) min_i Q_i(s, a): the clipped double Q of the twins, against overestimation."""
    return jnp.min(twin_q_values(net, params, obs, action), axis=0)


def td_target(
    next_value: jnp.ndarray,
    terminations: jnp.ndarray,
    gamma: float,
    rewards: jnp.ndarray | float = 0.0,
) -> jnp.ndarray:
    """y = r + gamma (1 - terminated) V(s'), a constant for the critic's gradient. Only true
    terminations stop the bootstrap. IQ-Learn has no reward (r = 0): it infers it from Q - y."""
    return jax.lax.stop_gradient(rewards + gamma * (1.0 - terminations) * next_value)


def critic_step(
    loss_fn: Callable[[Any], tuple[jnp.ndarray, Any]], params: Any, opt_state: Any, lr: jnp.ndarray
) -> tuple[Any, Any, jnp.ndarray, Any]:
    """One Adam step on ``loss_fn(params) -> (loss, aux)``: (params, opt_state, loss, aux)."""
    (loss, aux), grads = jax.value_and_grad(loss_fn, has_aux=True)(params)
    params, opt_state = adam_step(params, grads, opt_state, lr)
    return params, opt_state, loss, aux


def twin_td_step(
    net: MLP,
    params: Any,
    opt_state: Any,
    lr: jnp.ndarray,
    obs: jnp.ndarray,
    action: jnp.ndarray,
    target: jnp.ndarray,
) -> tuple[Any, Any, jnp.ndarray, jnp.ndarray]:
    """One Adam step of the twins on sum_i mean (Q_i(s, a) - y)^2: (params, opt_state, loss,
    mean Q)."""

    def loss(params):
        q = twin_q_values(net, params, obs, action)
        return jnp.sum(jnp.mean((q - target) ** 2, axis=-1)), jnp.mean(q)

    return critic_step(loss, params, opt_state, lr)
