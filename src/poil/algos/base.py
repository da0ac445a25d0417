"""What every algorithm provides, and the pieces shared by algorithms that train only a policy.

An algorithm is a module of pure functions over explicit state (see ``algos/poil.py``):
a frozen ``Config`` (static: the policy's shape, switches), a pytree ``Hparams`` of traced scalars
(so a grid of beta x lambda x seeds trains as one vmapped program), ``init`` and ``update``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from poil.nets.policy import PolicyParams, PolicySpec, init_policy

Batch = dict[str, jnp.ndarray]
Metrics = dict[str, jnp.ndarray]

# Adam with PyTorch's defaults (b1 0.9, b2 0.999, eps 1e-8). The learning rate is applied by
# hand so that it can be a traced, per-member hyper-parameter.
ADAM = optax.scale_by_adam()


def adam_step(params: Any, grads: Any, opt_state: Any, lr: jnp.ndarray) -> tuple[Any, Any]:
    """One Adam step with a traced learning rate: returns (new params, new optimiser state)."""
    updates, opt_state = ADAM.update(grads, opt_state)
    return jax.tree.map(lambda p, u: p - lr * u, params, updates), opt_state


def soft_update(target: Any, online: Any, tau: float) -> Any:
    """Polyak averaging of a target network: (1 - tau) target + tau online."""
    return jax.tree.map(lambda t, o: (1.0 - tau) * t + tau * o, target, online)


def target_copy(online: Any) -> Any:
    """A target network's starting parameters: a copy in distinct buffers, since the training
    call donates the whole state (online and target may not share memory)."""
    return jax.tree.map(jnp.copy, online)


class DataStats(NamedTuple):
    """What ``init`` needs from the data: state normalisation, the action bounds, and whatever an
    algorithm's ``prepare`` built from the data (``aux``, e.g. MCNN's memories)."""

    obs_mean: jnp.ndarray
    obs_std: jnp.ndarray
    action_low: jnp.ndarray
    action_high: jnp.ndarray
    aux: Any = None

    def policy_kwargs(self) -> dict[str, jnp.ndarray]:
        """The keyword arguments of ``init_policy``."""
        return {
            "obs_mean": self.obs_mean,
            "obs_std": self.obs_std,
            "action_low": self.action_low,
            "action_high": self.action_high,
        }


@struct.dataclass
class PolicyState:
    """Training state of a policy-only algorithm."""

    params: PolicyParams
    opt_state: Any
    key: jax.Array
    step: jnp.ndarray


def init_policy_state(key: jax.Array, spec: PolicySpec, stats: DataStats) -> PolicyState:
    k_params, k_state = jax.random.split(key)
    params = init_policy(k_params, spec, **stats.policy_kwargs())
    return PolicyState(params, ADAM.init(params["net"]), k_state, jnp.zeros((), jnp.int32))


def policy_gradient_step(
    state: PolicyState,
    loss_fn: Callable[[PolicyParams, jax.Array], tuple[jnp.ndarray, Metrics]],
    lr: jnp.ndarray,
) -> tuple[PolicyState, Metrics]:
    """One Adam step on ``loss_fn(params, key)``; only ``params['net']`` is trained."""
    key, sub = jax.random.split(state.key)

    def on_net(net):
        return loss_fn({**state.params, "net": net}, sub)

    (loss, metrics), grads = jax.value_and_grad(on_net, has_aux=True)(state.params["net"])
    net, opt_state = adam_step(state.params["net"], grads, state.opt_state, lr)
    params = {**state.params, "net": net}
    return PolicyState(params, opt_state, key, state.step + 1), {"loss": loss, **metrics}


@dataclass(frozen=True)
class Algorithm:
    """A registry entry: everything the training loop, CLI and evaluation need to know."""

    name: str
    config_cls: type
    hparams_cls: type
    init: Callable[[jax.Array, Any, Any, DataStats], Any]
    update: Callable[[Any, Any, Batch, Any], tuple[Any, Metrics]]
    policy_params: Callable[[Any], PolicyParams]
    summary: str
    batch_fields: tuple[str, ...] = ("observations", "actions")
    presets: dict[str, dict[str, Any]] = field(default_factory=dict)
    hparam_defaults: dict[str, float] = field(default_factory=dict)
    """Overrides of ``hparams_cls``'s defaults (algorithms that share one Hparams class)."""
    config_defaults: dict[str, Any] = field(default_factory=dict)
    """Fixed ``config_cls`` fields of this entry (e.g. which loss of a family)."""
    prepare: Callable[[Any, dict[str, np.ndarray]], tuple[dict[str, np.ndarray], Any]] | None = None
    """Host-side work on the training data before ``init``, once for all members: returns extra
    per-row fields (sampled like the others) and ``DataStats.aux``."""
    act: Callable[..., jnp.ndarray] | None = None
    """``act(config, params, obs, key, deterministic)`` -> environment action, for algorithms
    whose policy is not ``poil.nets.policy.act`` on ``config.policy``."""

    def default_hparams(self) -> Any:
        return self.hparams_cls(**self.hparam_defaults)

    def act_fn(self, config: Any, deterministic: bool = True) -> Callable[..., jnp.ndarray]:
        """``(params, obs, key) -> environment action`` of one member."""
        from functools import partial

        from poil.nets.policy import act

        if self.act is not None:
            return partial(self.act, config, deterministic=deterministic)
        return partial(act, config.policy, deterministic=deterministic)

    def make_config(self, policy: PolicySpec, **options: Any) -> Any:
        return self.config_cls(policy=policy, **{**self.config_defaults, **options})

    @property
    def hparam_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in fields(self.hparams_cls))

    @property
    def option_names(self) -> tuple[str, ...]:
        fixed = {"policy", *self.config_defaults}
        return tuple(f.name for f in fields(self.config_cls) if f.name not in fixed)
