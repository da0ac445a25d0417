"""MCNN + MLP: memory-consistent neural networks (Sridhar et al., ICLR 2024), the BC form.

Follows ``kaustubhsridhar/MCNN`` (``offlinerlkit/modules/actor_module.py`` MemActor, ``algo-name
mem_bc``). Memories are built once from the expert
observations (``poil.algos.memories``: growing neural gas with M = memory_frac * N nodes, each
snapped to its nearest data point), and every row's nearest memory (s_m, a_m) is precomputed by L2
distance on raw observations. The policy is

    a(s) = a_m e^(-10 lam d) + L (1 - e^(-10 lam d)) h_beta(W f(s)),   d = ||z(s) - z(s_m)||_2,

with z the state normalisation (training mean, std + 1e-3), f an MLP on z(s) and W a linear layer
(one network ``hidden -> act_dim``), h_beta(x) = 2 g_beta((x + 1) / 2) - 1 and
g_beta(y) = LeakyReLU_beta(y) - (1 - beta) ReLU(y - 1): a hard tanh whose slope outside [-1, 1]
is beta, annealed as beta = max(0.99 (1 - floor(step / 10) / 10), 0) (0 after 100 updates, and 0
at inference). Loss: mean squared error to the expert action. Actions are in poil's normalised
[-1, 1] units, so ``max_action`` is 1; at d = 0 the output is exactly the memory's action, far
from every memory it is L times the bounded network output.

At evaluation the nearest memory is found on raw observations, then d is computed on normalised
ones, as in ``MemTD3BCPolicy.select_action``. The memories ride in the policy parameters (not
trained), so a checkpoint evaluates on its own. Departure: none in the method; the official
code evaluates 20 episodes per epoch, here the shared protocol applies.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from poil.algos.base import Algorithm, PolicyState, hparams_struct, policy_gradient_step
from poil.algos.memories import build_memories
from poil.algos.params import MCNNParams
from poil.nets.mlp import MLP
from poil.nets.optim import ADAM
from poil.nets.policy import (
    PolicySpec,
    init_policy,
    normalize_action,
    normalize_obs,
    to_env_action,
)
from poil.types import Batch, DataStats, Metrics


@dataclass(frozen=True)
class Config:
    policy: PolicySpec
    memory_frac: float = MCNNParams.default("memory_frac")
    """Memories as a fraction of the training rows (official: 0.025, 0.05 or 0.1)."""
    lipschitz: float = MCNNParams.default("lipschitz")
    """L, the bound on the network's contribution (official ``Lipz``)."""
    memory_seed: int = MCNNParams.default("memory_seed")
    """Seed of the neural gas (start nodes, sample order); one memory set for all members."""

    @property
    def network(self) -> MLP:
        return MLP((*self.policy.hidden, self.policy.act_dim))


Hparams = hparams_struct(MCNNParams)
"""``distance_scale``: lambda of the exponent e^(-10 lambda d) (official ``lamda``)."""


def prepare(cfg: Config, data: dict[str, np.ndarray]) -> tuple[dict[str, np.ndarray], dict]:
    """Build the memories; returns each row's nearest memory and the memory set."""
    mem = build_memories(data["observations"], data["actions"], cfg.memory_frac, cfg.memory_seed)
    rows = {
        "mem_observations": mem.observations[mem.row_memory],
        "mem_actions": mem.actions[mem.row_memory],
    }
    return rows, {"memory_observations": mem.observations, "memory_actions": mem.actions}


def init(key: jax.Array, cfg: Config, hp: Hparams, stats: DataStats) -> PolicyState:
    if stats.aux is None:
        raise ValueError("mcnn: init needs the memories that mcnn.prepare builds from the data")
    k_params, k_state = jax.random.split(key)
    params = init_policy(k_params, cfg.policy, **stats.policy_kwargs())
    params["net"] = cfg.network.init(k_params, jnp.zeros((1, cfg.policy.obs_dim)))["params"]
    params["memory_observations"] = jnp.asarray(stats.aux["memory_observations"])
    params["memory_actions"] = normalize_action(params, jnp.asarray(stats.aux["memory_actions"]))
    params["lam"] = jnp.asarray(hp.distance_scale, jnp.float32)
    return PolicyState(params, ADAM.init(params["net"]), k_state, jnp.zeros((), jnp.int32))


def hard_tanh(x: jnp.ndarray, beta: jnp.ndarray) -> jnp.ndarray:
    """h_beta: identity on [-1, 1], slope beta outside (beta = 0: clip to [-1, 1])."""

    def g(y):
        return jnp.where(y > 0, y, beta * y) - (1.0 - beta) * jax.nn.relu(y - 1.0)

    return 2.0 * g((x + 1.0) / 2.0) - 1.0


def beta_schedule(step: jnp.ndarray) -> jnp.ndarray:
    return jnp.maximum(0.99 * (1.0 - jnp.floor(step / 10) / 10), 0.0)


def interpolate(
    cfg: Config,
    params: dict,
    obs: jnp.ndarray,
    mem_obs: jnp.ndarray,
    mem_action: jnp.ndarray,
    beta: jnp.ndarray,
) -> jnp.ndarray:
    """The normalised action a(s) for raw observations and their memories (normalised actions)."""
    z, z_mem = normalize_obs(params, obs), normalize_obs(params, mem_obs)
    d = jnp.sqrt(jnp.sum((z - z_mem) ** 2, axis=-1, keepdims=True))
    weight = jnp.exp(-10.0 * params["lam"] * d)
    net = hard_tanh(cfg.network.apply({"params": params["net"]}, z), beta)
    return mem_action * weight + cfg.lipschitz * (1.0 - weight) * net


def nearest_memory(params: dict, obs: jnp.ndarray) -> jnp.ndarray:
    """Index of the nearest memory by L2 distance on raw observations."""
    mem = params["memory_observations"]
    score = jnp.sum(mem**2, axis=-1) - 2.0 * obs @ mem.T  # ||obs||^2 is the same per row
    return jnp.argmin(score, axis=-1)


def act(
    cfg: Config,
    params: dict,
    obs: jnp.ndarray,
    key: jax.Array | None = None,
    deterministic: bool = True,
) -> jnp.ndarray:
    """Environment action (MCNN is deterministic; ``key`` is unused)."""
    idx = nearest_memory(params, obs)
    a = interpolate(
        cfg,
        params,
        obs,
        params["memory_observations"][idx],
        params["memory_actions"][idx],
        jnp.zeros(()),
    )
    return to_env_action(params, jnp.clip(a, -1.0, 1.0))


def update(
    cfg: Config, state: PolicyState, batch: Batch, hp: Hparams
) -> tuple[PolicyState, Metrics]:
    beta = beta_schedule(state.step.astype(jnp.float32))

    def loss_fn(params, key):
        a = interpolate(
            cfg,
            params,
            batch["observations"],
            batch["mem_observations"],
            normalize_action(params, batch["mem_actions"]),
            beta,
        )
        target = normalize_action(params, batch["actions"])
        return jnp.mean(jnp.sum((a - target) ** 2, axis=-1)), {"beta": beta}

    return policy_gradient_step(state, loss_fn, hp.lr)


SUMMARY = "MCNN + MLP: neural-gas memories, Lipschitz interpolation, MSE (Sridhar et al. 2024)"
MEMORY_FIELDS = ("observations", "actions", "mem_observations", "mem_actions")
ALGORITHM = Algorithm.of(
    __name__, "mcnn", SUMMARY, batch_fields=MEMORY_FIELDS, scores_expert_actions=False
)
