"""O-DICE, offline imitation form (Mao et al., ICLR 2024; ``maoliyuan/ODICE-Pytorch``,
``odice.py::orthogonal_true_g_update`` with ``main_odice_il.py``'s settings).

Rewards are 0 (imitation from expert data alone). With twin value nets V_1, V_2, their EMA
target Vbar, and Pearson chi^2's conjugate f*(x) = x w - (w - 1)^2, w = max(x / 2 + 1, 0):

    forward residual   dF = r + gamma (1 - done) Vbar(s') - V(s)
    backward residual  dB = r + gamma (1 - done) V(s') - Vbar(s)
    gF = grad Lambda mean f*(dF),   gB = grad Lambda eta mean f*(dB)    (over all V parameters)
    g  = gF + (gB - c gF),  c = <gF, gB> / max(||gF||^2, 1e-10)         (orthogonal gradient)
    value step: grad[(1 - Lambda) mean V(s)] + g, one Adam step
    policy: weighted BC, mean(w (-log pi(a|s))), w = min(max(dF, 0), 100) (detached; dF of
    both heads, averaged), Adam with L2 weight decay (PyTorch's ``weight_decay``).

As coded officially, the policy weight uses max(dF, 0), not (f')^-1(dF) = max(dF / 2 + 1, 0).

Departures, and why: the policy is poil's shared Gaussian policy (state-dependent log-std, the
head chosen by ``--head``) so that every method has the same network; the official 1024x2
policy with a tanh on the mean is available as ``--hidden 1024 1024``. ``lam`` is O-DICE's
Lambda (0.4) and ``eta`` its eta (1.0); learning rate 1e-4 and weight decay 1e-5 (Hopper's
value in ``run_offline_il.sh``; Walker2d used 1e-3) are the official IL settings.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
from flax import struct
from jax.flatten_util import ravel_pytree

from poil.algos.base import TRANSITION_FIELDS, Algorithm, hparams_struct
from poil.algos.params import ODICEParams
from poil.nets.mlp import MLP, apply_stacked, init_stacked
from poil.nets.optim import ADAM, adam_step, soft_update, target_copy
from poil.nets.policy import (
    PolicySpec,
    distribution,
    init_policy,
    log_prob,
    normalize_action,
    normalize_obs,
)
from poil.types import Batch, DataStats, Metrics


@dataclass(frozen=True)
class Config:
    policy: PolicySpec
    value_hidden: tuple[int, ...] = (256, 256)
    gamma: float = 0.99
    tau: float = 0.005

    @property
    def value(self) -> MLP:
        return MLP((*self.value_hidden, 1))


Hparams = hparams_struct(ODICEParams)


@struct.dataclass
class State:
    policy: dict
    value: dict  # twin value nets stacked on a leading axis of 2
    target_value: dict
    policy_opt: object
    value_opt: object
    key: jax.Array
    step: jnp.ndarray


def init(key: jax.Array, cfg: Config, hp: Hparams, stats: DataStats) -> State:
    k_pi, k_v, k_state = jax.random.split(key, 3)
    policy = init_policy(k_pi, cfg.policy, **stats.policy_kwargs())
    value = init_stacked(cfg.value, k_v, cfg.policy.obs_dim)
    target = target_copy(value)
    return State(
        policy,
        value,
        target,
        ADAM.init(policy["net"]),
        ADAM.init(value),
        k_state,
        jnp.zeros((), jnp.int32),
    )


def pearson_conjugate(x: jnp.ndarray) -> jnp.ndarray:
    """f*(x) of Pearson chi^2 as coded: x w - (w - 1)^2 with w = max(x / 2 + 1, 0)."""
    w = jax.nn.relu(x / 2.0 + 1.0)
    return x * w - (w - 1.0) ** 2


def orthogonal_combination(g_forward: jnp.ndarray, g_backward: jnp.ndarray) -> jnp.ndarray:
    """gF + (gB - c gF), c = <gF, gB> / max(||gF||^2, 1e-10): gB projected normal to gF, added."""
    c = jnp.dot(g_forward, g_backward) / jnp.maximum(jnp.dot(g_forward, g_forward), 1e-10)
    return g_forward + (g_backward - c * g_forward)


def _values(cfg: Config, params: dict, obs: jnp.ndarray) -> jnp.ndarray:
    """(2, B) values of both heads for normalised observations."""
    return apply_stacked(cfg.value, params, obs)


def update(cfg: Config, state: State, batch: Batch, hp: Hparams) -> tuple[State, Metrics]:
    pol = state.policy
    # The value nets see states normalised like the policy's (dataset mean and std).
    norm = normalize_obs(pol, batch["observations"])
    norm_next = normalize_obs(pol, batch["next_observations"])
    discount = cfg.gamma * (1.0 - batch["terminations"])
    v_bar = _values(cfg, state.target_value, norm)
    v_bar_next = _values(cfg, state.target_value, norm_next)

    flat, unravel = ravel_pytree(state.value)

    def forward_loss(v_s):
        d_f = discount * v_bar_next - v_s  # r = 0
        return hp.residual_weight * jnp.mean(pearson_conjugate(d_f)), d_f

    def backward_loss(theta):
        d_b = discount * _values(cfg, unravel(theta), norm_next) - v_bar
        return hp.residual_weight * hp.backward_weight * jnp.mean(pearson_conjugate(d_b))

    def mean_value(v_s):
        return (1.0 - hp.residual_weight) * jnp.mean(v_s)

    # V(s) feeds both the forward residual and the mean value: one forward pass, two backward
    # passes from its VJP (the forward gradient must stay apart for the orthogonal step).
    v_s, v_s_vjp = jax.vjp(lambda theta: _values(cfg, unravel(theta), norm), flat)
    (loss_f, d_f), ct_f = jax.value_and_grad(forward_loss, has_aux=True)(v_s)
    loss_v, ct_v = jax.value_and_grad(mean_value)(v_s)
    (g_f,), (g_v,) = v_s_vjp(ct_f), v_s_vjp(ct_v)
    loss_b, g_b = jax.value_and_grad(backward_loss)(flat)
    grad = unravel(g_v + orthogonal_combination(g_f, g_b))
    value, value_opt = adam_step(state.value, grad, state.value_opt, hp.lr)

    weight = jax.lax.stop_gradient(jnp.clip(jnp.mean(d_f, axis=0), 0.0, 100.0))

    def policy_loss(net):
        params = {**pol, "net": net}
        mean, log_std = distribution(cfg.policy, params, batch["observations"])
        logp = log_prob(cfg.policy, mean, log_std, normalize_action(params, batch["actions"]))
        return jnp.mean(weight * -logp), logp

    (loss_pi, logp), g_pi = jax.value_and_grad(policy_loss, has_aux=True)(pol["net"])
    g_pi = jax.tree.map(lambda g, p: g + hp.weight_decay * p, g_pi, pol["net"])  # torch L2 decay
    net, policy_opt = adam_step(pol["net"], g_pi, state.policy_opt, hp.lr)
    target = soft_update(state.target_value, value, cfg.tau)
    new = State(
        {**pol, "net": net}, value, target, policy_opt, value_opt, state.key, state.step + 1
    )
    return new, {
        "loss": loss_pi,
        "value_loss": loss_f + loss_b + loss_v,
        "weight_mean": jnp.mean(weight),
        "weight_positive": jnp.mean(weight > 0),
        "logp_expert": jnp.mean(logp),
        "value_mean": jnp.mean(v_bar),
    }


def policy_params(state: State) -> dict:
    return state.policy


SUMMARY = "O-DICE (IL form): orthogonal-gradient chi^2 DICE value, weighted BC policy"
ALGORITHM = Algorithm.of(__name__, "odice", SUMMARY, batch_fields=TRANSITION_FIELDS)
