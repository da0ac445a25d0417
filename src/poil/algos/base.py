"""What every algorithm provides, and the pieces shared by algorithms that train only a policy.

An algorithm is a module of pure functions over explicit state (see ``algos/poil.py``):
a frozen ``Config`` (static: the policy's shape, switches), a pytree ``Hparams`` of traced scalars
(so a grid of beta x lambda x seeds trains as one vmapped program), ``init`` and ``update``;
where it needs them, ``policy_params`` (the policy in its state, if that is not
``state.params``), ``prepare`` and ``act``. :meth:`Algorithm.of` makes its registry entry
from those names.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from poil.algos.params import PARAMS, Negative, NegativeGrad, Params
from poil.nets.optim import ADAM, adam_step
from poil.nets.policy import (
    PolicyParams,
    PolicySpec,
    init_policy,
    latent_log_prob,
    sample_latent,
)
from poil.types import Batch, DataStats, Metrics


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


def negative_latent_and_log_prob(
    spec: PolicySpec,
    mean: jnp.ndarray,
    log_std: jnp.ndarray,
    key: jax.Array,
    negative: Negative,
    negative_grad: NegativeGrad,
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """(latent u, log pi(a|s)) of the negative action a = head(u), with ``negative_grad``'s
    gradients; the latent is returned too, for losses that score it under another model (DPO)."""
    u = sample_latent(mean, log_std, key) if negative == "sample" else mean
    if negative_grad == "detach":
        u = jax.lax.stop_gradient(u)
    logp = latent_log_prob(spec, mean, log_std, u)
    if negative_grad == "stop":
        logp = jax.lax.stop_gradient(logp)
    return u, logp


TRANSITION_FIELDS = ("observations", "actions", "next_observations", "terminations")
"""The batch of the algorithms that learn a value: each row's transition."""


def policy_state_params(state: PolicyState) -> PolicyParams:
    """The policy of a policy-only algorithm's state."""
    return state.params


def hparams_struct(params: type[Params], name: str = "Hparams") -> type:
    """The traced hyper-parameters of ``params`` as a pytree: one float each, under the field
    names, defaulting to ``params``'s defaults (the algorithm's ``Hparams``)."""
    traced = {n: p.default for n, p in params.declared().items() if p.traced}
    namespace = {"__annotations__": dict.fromkeys(traced, float), **traced}
    return struct.dataclass(type(name, (), namespace))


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
    config_defaults: dict[str, Any] = field(default_factory=dict)
    """Fixed ``config_cls`` fields of this entry (e.g. which loss of a family)."""
    prepare: Callable[[Any, dict[str, np.ndarray]], tuple[dict[str, np.ndarray], Any]] | None = None
    """Host-side work on the training data before ``init``, once for all members: returns extra
    per-row fields (sampled like the others) and ``DataStats.aux``."""
    act: Callable[..., jnp.ndarray] | None = None
    """``act(config, params, obs, key, deterministic)`` -> environment action, for algorithms
    whose policy is not ``poil.nets.policy.act`` on ``config.policy``."""
    scores_expert_actions: bool = True
    """Whether the loss computes log pi(a_E|s) of the expert's actions (where the tanh head's
    clamp of actions at +-1 sets its scale); MSE, critics and memories do not."""

    @property
    def params(self) -> type[Params]:
        """The algorithm's parameters (``poil.algos.params``): names, defaults, help."""
        return PARAMS[self.name]

    @classmethod
    def of(cls, module: str, name: str, summary: str, **fields: Any) -> Algorithm:
        """The registry entry of the algorithm module ``module`` (its ``__name__``), from the
        names the module docstring lists; ``fields`` set the others, or override them (one
        module, several entries)."""
        import sys

        found = vars(sys.modules[module])
        names = ("update", "policy_params", "prepare", "act")
        entry = {
            "config_cls": found["Config"],
            "hparams_cls": found["Hparams"],
            "init": found["init"],
            "policy_params": policy_state_params,
            **{n: found[n] for n in names if n in found},
        }
        return cls(name=name, summary=summary, **{**entry, **fields})

    def default_hparams(self) -> Any:
        return self.hparams_cls(**{n: self.params.default(n) for n in self.hparam_names})

    def hparams(self, recorded: dict[str, float]) -> Any:
        """The ``Hparams`` of a member's hyper-parameters as runs record them (record names)."""
        return self.hparams_cls(
            **{self.params.own_name(k): jnp.float32(v) for k, v in recorded.items()}
        )

    def act_fn(self, config: Any, deterministic: bool = True) -> Callable[..., jnp.ndarray]:
        """``(params, obs, key) -> environment action`` of one member."""
        from functools import partial

        from poil.nets.policy import act

        if self.act is not None:
            return partial(self.act, config, deterministic=deterministic)
        return partial(act, config.policy, deterministic=deterministic)

    def make_config(self, policy: PolicySpec, **options: Any) -> Any:
        """The algorithm's ``Config``: the policy, its options (the defaults where unset)."""
        defaults = {n: self.params.default(n) for n in self.option_names}
        return self.config_cls(policy=policy, **{**defaults, **self.config_defaults, **options})

    @property
    def hparam_names(self) -> tuple[str, ...]:
        return self.params.hparam_names()

    @property
    def option_names(self) -> tuple[str, ...]:
        return self.params.option_names()
