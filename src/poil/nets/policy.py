"""Gaussian policies with two heads, sharing one MLP torso.

The network maps a (normalised) state to a mean and a log-std, clamped to
``[log_std_min, log_std_max]``: a second output of the network (``log_std="state"``, SAC-style
actors) or one learned vector for every state (``log_std="vector"``, the ``nn.Parameter`` that many
PyTorch Gaussian actors carry), stored beside the layers as ``params["net"]["log_std"]``.
A *latent* ``u ~ N(mean, std)`` becomes the action through the head:

* ``tanh``: a = tanh(u). log pi(a|s) = log N(u) - sum log(1 - tanh(u)^2) (exact change of
  variables). Expert actions sitting exactly at +-1 have u = atanh(+-1) = inf, so they are clipped
  to +-(1 - tanh_eps) before ``atanh``; the deterministic action is tanh(mean).
  ``tanh_eps`` sets how far out such an action lands (atanh(1 - 1e-6) = 7.25) and therefore the
  scale of log pi(a_E|s): it is part of the method's configuration and recorded with every run.
* ``gauss``: a = u, a plain Gaussian on the action; the environment clips, and the deterministic
  action is clip(mean, -1, 1). Expert actions at the bounds need no special treatment.

Policies work in a normalised action space [-1, 1]; the environment's bounds and the state
normalisation (dataset mean and std) are stored in the parameters, so that evaluation and export
apply exactly what training used.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import jax
import jax.numpy as jnp
import numpy as np

from poil.nets.mlp import ACTIVATIONS, INITS, MLP, Activation, Init

Head = Literal["tanh", "gauss"]
LogStd = Literal["state", "vector"]
PolicyParams = dict[str, Any]
_LOG_2PI = float(np.log(2.0 * np.pi))
LOG_STD_PARAM = "log_std"
"""The key of the state-independent log-std vector in ``params["net"]``."""


@dataclass(frozen=True)
class PolicySpec:
    """Static description of a policy (shapes, switches); hashable, so jit treats it as static."""

    obs_dim: int
    act_dim: int
    hidden: tuple[int, ...] = (256, 256)
    head: Head = "gauss"
    log_std_min: float = -5.0
    log_std_max: float = 2.0
    tanh_eps: float = 1e-6
    log_std: LogStd = "state"
    activation: Activation = "relu"
    init: Init = "flax"

    def __post_init__(self) -> None:
        if self.head not in ("tanh", "gauss"):
            raise ValueError(f"policy head: expected 'tanh' or 'gauss', got {self.head!r}")
        if self.log_std not in ("state", "vector"):
            raise ValueError(f"policy log_std: expected 'state' or 'vector', got {self.log_std!r}")
        if self.activation not in ACTIVATIONS:
            raise ValueError(
                f"policy activation: expected one of {', '.join(ACTIVATIONS)}, got "
                f"{self.activation!r}"
            )
        if self.init not in INITS:
            raise ValueError(f"policy init: expected one of {', '.join(INITS)}, got {self.init!r}")

    @property
    def network(self) -> MLP:
        outputs = 2 * self.act_dim if self.log_std == "state" else self.act_dim
        return MLP((*self.hidden, outputs), activation=self.activation, layer_init=self.init)


def init_policy(
    key: jax.Array,
    spec: PolicySpec,
    *,
    obs_mean: np.ndarray | None = None,
    obs_std: np.ndarray | None = None,
    action_low: np.ndarray | None = None,
    action_high: np.ndarray | None = None,
) -> PolicyParams:
    """Fresh parameters; normalisation statistics default to the identity and bounds to +-1."""
    net = dict(spec.network.init(key, jnp.zeros((1, spec.obs_dim), jnp.float32))["params"])
    if spec.log_std == "vector":
        net[LOG_STD_PARAM] = jnp.zeros((spec.act_dim,), jnp.float32)

    def const(x, fill):
        return jnp.full((x,), fill, jnp.float32)

    return {
        "net": net,
        "obs_mean": const(spec.obs_dim, 0.0)
        if obs_mean is None
        else jnp.asarray(obs_mean, jnp.float32),
        "obs_std": const(spec.obs_dim, 1.0)
        if obs_std is None
        else jnp.asarray(obs_std, jnp.float32),
        "action_low": const(spec.act_dim, -1.0)
        if action_low is None
        else jnp.asarray(action_low, jnp.float32),
        "action_high": const(spec.act_dim, 1.0)
        if action_high is None
        else jnp.asarray(action_high, jnp.float32),
    }


def normalize_obs(params: PolicyParams, obs: jnp.ndarray) -> jnp.ndarray:
    """Raw observations -> normalised with the statistics stored in the policy (critics, values
    and memory distances use the same)."""
    return (obs - params["obs_mean"]) / params["obs_std"]


def distribution(
    spec: PolicySpec, params: PolicyParams, obs: jnp.ndarray
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """(mean, log_std) of the latent Gaussian for raw environment observations."""
    x = normalize_obs(params, obs)
    net = params["net"]
    if spec.log_std == "vector":
        layers = {k: v for k, v in net.items() if k != LOG_STD_PARAM}
        mean = spec.network.apply({"params": layers}, x)
        raw_log_std = jnp.broadcast_to(net[LOG_STD_PARAM], mean.shape)
    else:
        mean, raw_log_std = jnp.split(spec.network.apply({"params": net}, x), 2, axis=-1)
    return mean, jnp.clip(raw_log_std, spec.log_std_min, spec.log_std_max)


def gaussian_log_prob(mean: jnp.ndarray, log_std: jnp.ndarray, u: jnp.ndarray) -> jnp.ndarray:
    """Diagonal Gaussian log-density, summed over the action dimension."""
    z = (u - mean) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * z**2 - log_std - 0.5 * _LOG_2PI, axis=-1)


def tanh_log_det(u: jnp.ndarray) -> jnp.ndarray:
    """sum log(1 - tanh(u)^2), written stably as 2 (log 2 - u - softplus(-2u))."""
    return jnp.sum(2.0 * (jnp.log(2.0) - u - jax.nn.softplus(-2.0 * u)), axis=-1)


def latent_log_prob(
    spec: PolicySpec, mean: jnp.ndarray, log_std: jnp.ndarray, u: jnp.ndarray
) -> jnp.ndarray:
    """log pi(a|s) of the action a = head(u), given the latent u."""
    logp = gaussian_log_prob(mean, log_std, u)
    return logp - tanh_log_det(u) if spec.head == "tanh" else logp


CLAMPED_WARNING_SHARE = 0.01
"""The share of demonstrated action values clamped by the tanh head above which training warns."""


def clamped_actions_warning(actions: np.ndarray, tanh_eps: float) -> str | None:
    """A warning, before training, when more than :data:`CLAMPED_WARNING_SHARE` of the
    demonstrations' (normalised) action values lie beyond the tanh head's clamp ±(1 - tanh_eps):
    each then adds log(1 - a^2) at the clamp to log pi(a_E|s), a term set by ``tanh_eps`` alone
    that can outweigh the rest of the loss (door: 16% of its values at ±1)."""
    bound = 1.0 - tanh_eps
    share = float(np.mean(np.abs(actions) > bound))
    if share <= CLAMPED_WARNING_SHARE:
        return None
    per_dimension = float(np.log1p(-(bound**2)))
    return (
        f"{share:.0%} of the demonstrations' action values are at the bounds (beyond "
        f"±{bound:g}); the tanh head clamps them there (latent {np.arctanh(bound):.2f}), where "
        f"each adds log(1 - a²) = {per_dimension:.1f} to log pi(a_E|s): see --tanh-eps "
        "(1e-3 is reading H1ε) or --head gauss"
    )


def action_to_latent(spec: PolicySpec, action: jnp.ndarray) -> jnp.ndarray:
    """The latent u of a normalised action (atanh after clipping by tanh_eps, for the tanh head)."""
    if spec.head == "tanh":
        bound = 1.0 - spec.tanh_eps
        return jnp.arctanh(jnp.clip(action, -bound, bound))
    return action


def log_prob(
    spec: PolicySpec, mean: jnp.ndarray, log_std: jnp.ndarray, action: jnp.ndarray
) -> jnp.ndarray:
    """log pi(a|s) of a normalised action in [-1, 1]."""
    return latent_log_prob(spec, mean, log_std, action_to_latent(spec, action))


def sample_latent(mean: jnp.ndarray, log_std: jnp.ndarray, key: jax.Array) -> jnp.ndarray:
    """A reparameterised latent sample u = mean + std * noise (gradients flow through it)."""
    return mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape, mean.dtype)


def latent_to_action(spec: PolicySpec, u: jnp.ndarray) -> jnp.ndarray:
    """The normalised action in [-1, 1] for the latent u (clipped for the gauss head)."""
    return jnp.tanh(u) if spec.head == "tanh" else jnp.clip(u, -1.0, 1.0)


def normalize_action(params: PolicyParams, action: jnp.ndarray) -> jnp.ndarray:
    """Environment action -> [-1, 1]."""
    low, high = params["action_low"], params["action_high"]
    return 2.0 * (action - low) / (high - low) - 1.0


def to_env_action(params: PolicyParams, action: jnp.ndarray) -> jnp.ndarray:
    """[-1, 1] -> environment action."""
    low, high = params["action_low"], params["action_high"]
    return low + 0.5 * (action + 1.0) * (high - low)


def act(
    spec: PolicySpec,
    params: PolicyParams,
    obs: jnp.ndarray,
    key: jax.Array | None = None,
    deterministic: bool = True,
) -> jnp.ndarray:
    """Environment action for raw observations: head(mean) if deterministic, else head(sample)."""
    mean, log_std = distribution(spec, params, obs)
    u = mean if deterministic else sample_latent(mean, log_std, key)
    return to_env_action(params, latent_to_action(spec, u))
