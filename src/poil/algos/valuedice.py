"""ValueDICE, offline (Kostrikov et al., ICLR 2020; ``google-research/value_dice``,
``value_dice.py::ValueDICE.update`` with ``replay_regularization = 0``).

With nu(s, a) over states augmented by an absorbing indicator, expert pairs (s, a_E, s'),
a0 ~ pi(.|s) and a' ~ pi(.|s') (reparameterised: gradients reach the policy), and the expert
states of the batch as initial states ("initial state augmentation"):

    diff = nu(s, a_E) - gamma nu(s', a')
    J    = log mean exp(diff) - (1 - gamma) mean nu(s, a0)
    nu minimises  J + 10 * GP;   pi minimises  -J + 1e-4 * sum offdiag(W^T W)^2  (orthogonal reg.)

Absorbing states (the paper's ``AbsorbingWrapper``): a transition that terminated leads to the
absorbing state (zero state, indicator 1), and each such row brings an absorbing -> absorbing
row with a zero action, weighted into the log-mean-exp. The policy itself does not see the
indicator (it is poil's shared policy); at the absorbing state it acts on the all-zero state,
and nu tells that state apart by the indicator.

Gradient penalty: offline there is no replay buffer to interpolate with, so GP = mean(
(||grad nu(x_mix)|| - 1)^2 ) at random convex mixes of expert pairs (s, a_E) and policy pairs
(s, a0) at the same states. lr: nu 1e-3, actor 1e-5 (train_eval.py flags).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
from flax import struct

from poil.algos.base import TRANSITION_FIELDS, Algorithm, hparams_struct
from poil.algos.params import ValueDICEParams
from poil.nets.mlp import MLP
from poil.nets.optim import ADAM, adam_step
from poil.nets.policy import (
    PolicySpec,
    distribution,
    init_policy,
    latent_to_action,
    normalize_action,
    normalize_obs,
    sample_latent,
)
from poil.types import Batch, DataStats, Metrics

GP_WEIGHT = 10.0
ORTHOGONAL_WEIGHT = 1e-4


@dataclass(frozen=True)
class Config:
    policy: PolicySpec
    nu_hidden: tuple[int, ...] = (256, 256)
    gamma: float = 0.99

    @property
    def nu(self) -> MLP:
        return MLP((*self.nu_hidden, 1))


Hparams = hparams_struct(ValueDICEParams)


@struct.dataclass
class State:
    policy: dict
    nu: dict
    policy_opt: object
    nu_opt: object
    key: jax.Array
    step: jnp.ndarray


def init(key: jax.Array, cfg: Config, hp: Hparams, stats: DataStats) -> State:
    k_pi, k_nu, k_state = jax.random.split(key, 3)
    policy = init_policy(k_pi, cfg.policy, **stats.policy_kwargs())
    dummy = jnp.zeros((1, cfg.policy.obs_dim + 1 + cfg.policy.act_dim))
    nu = cfg.nu.init(k_nu, dummy)["params"]
    return State(
        policy, nu, ADAM.init(policy["net"]), ADAM.init(nu), k_state, jnp.zeros((), jnp.int32)
    )


def orthogonal_regulariser(net: dict) -> jnp.ndarray:
    """sum over dense kernels of the squared off-diagonal entries of W^T W."""
    total = 0.0
    for layer in net.values():
        w = layer["kernel"]
        gram = w.T @ w
        total = total + jnp.sum((gram * (1.0 - jnp.eye(gram.shape[0]))) ** 2)
    return total


def weighted_log_mean_exp(x: jnp.ndarray, w: jnp.ndarray) -> jnp.ndarray:
    """log(sum_i w_i exp(x_i) / sum_i w_i)."""
    return jax.nn.logsumexp(x, b=w / jnp.sum(w))


def update(cfg: Config, state: State, batch: Batch, hp: Hparams) -> tuple[State, Metrics]:
    key, k0, k1, k2, k_mix = jax.random.split(state.key, 5)
    pol, spec = state.policy, cfg.policy
    obs, next_obs = batch["observations"], batch["next_observations"]
    done = batch["terminations"]
    n = obs.shape[0]

    def norm(o):
        return normalize_obs(pol, o)

    zeros = jnp.zeros_like(obs)
    absorbing_ind = jnp.ones((n, 1))
    s = jnp.concatenate([norm(obs), jnp.zeros((n, 1))], -1)
    # terminated rows lead to the absorbing state (zero state, indicator 1)
    s_next = jnp.where(
        done[:, None] > 0,
        jnp.concatenate([zeros, absorbing_ind], -1),
        jnp.concatenate([norm(next_obs), jnp.zeros((n, 1))], -1),
    )
    s_abs = jnp.concatenate([zeros, absorbing_ind], -1)
    a_e = normalize_action(pol, batch["actions"])

    def pi_action(net, raw_obs, k):
        params = {**pol, "net": net}
        mean, log_std = distribution(spec, params, raw_obs)
        return latent_to_action(spec, sample_latent(mean, log_std, k))

    def nu_of(nu, states, actions):
        return cfg.nu.apply({"params": nu}, jnp.concatenate([states, actions], -1))[..., 0]

    # the policy acts on raw observations; at the absorbing state on the all-zero observation
    raw_next = jnp.where(done[:, None] > 0, zeros, next_obs)

    def objective(nu, net):
        a0 = pi_action(net, obs, k0)
        a_next = pi_action(net, raw_next, k1)
        a_abs = pi_action(net, zeros, k2)
        diff = nu_of(nu, s, a_e) - cfg.gamma * nu_of(nu, s_next, a_next)
        diff_abs = nu_of(nu, s_abs, jnp.zeros_like(a_e)) - cfg.gamma * nu_of(nu, s_abs, a_abs)
        x = jnp.concatenate([diff, diff_abs])
        w = jnp.concatenate([jnp.ones(n), done])  # absorbing rows only where an episode ended
        j = weighted_log_mean_exp(x, w) - (1.0 - cfg.gamma) * jnp.mean(nu_of(nu, s, a0))
        return j, a0

    def gradient_penalty(nu, a0):
        eps = jax.random.uniform(k_mix, (n, 1))
        mix = jnp.concatenate([s, eps * a_e + (1 - eps) * jax.lax.stop_gradient(a0)], -1)
        grads = jax.vmap(jax.grad(lambda x: cfg.nu.apply({"params": nu}, x[None])[0, 0]))(mix)
        return jnp.mean((jnp.linalg.norm(grads + 1e-12, axis=-1) - 1.0) ** 2)

    (j, a0), (g_nu, g_net) = jax.value_and_grad(objective, argnums=(0, 1), has_aux=True)(
        state.nu, pol["net"]
    )
    gp, g_gp = jax.value_and_grad(gradient_penalty)(state.nu, a0)
    orth, g_orth = jax.value_and_grad(orthogonal_regulariser)(pol["net"])
    g_nu = jax.tree.map(lambda a, b: a + GP_WEIGHT * b, g_nu, g_gp)
    g_net = jax.tree.map(lambda a, b: -a + ORTHOGONAL_WEIGHT * b, g_net, g_orth)

    nu, nu_opt = adam_step(state.nu, g_nu, state.nu_opt, hp.lr)
    net, policy_opt = adam_step(pol["net"], g_net, state.policy_opt, hp.actor_lr)
    new = State({**pol, "net": net}, nu, policy_opt, nu_opt, key, state.step + 1)
    return new, {"loss": -j, "objective": j, "gradient_penalty": gp, "orthogonal_reg": orth}


def policy_params(state: State) -> dict:
    return state.policy


SUMMARY = "ValueDICE offline (replay regularisation 0, absorbing states, GP, orthogonal reg.)"
ALGORITHM = Algorithm.of(
    __name__, "valuedice", SUMMARY, batch_fields=TRANSITION_FIELDS, scores_expert_actions=False
)
