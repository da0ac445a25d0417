"""Multi-layer perceptrons (flax.linen): their activation and how their layers start."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal

import flax.linen as nn
import jax
import jax.numpy as jnp

Activation = Literal["relu", "tanh", "elu", "silu"]
ACTIVATIONS = {"relu": nn.relu, "tanh": jnp.tanh, "elu": nn.elu, "silu": nn.silu}
"""The hidden layers' nonlinearity, by name (``poil.data.expert_policy`` has their numpy forms)."""

Init = Literal["flax", "torch"]
"""How the dense layers start: flax's default (LeCun-normal kernel, zero bias) or PyTorch's
``nn.Linear`` default (kernel and bias uniform in +-1/sqrt(fan_in)), the init of the PyTorch code
papers' baselines were run with."""
INITS = ("flax", "torch")


def _torch_uniform(fan_in: int):
    """U(-1/sqrt(fan_in), 1/sqrt(fan_in)): ``nn.Linear.reset_parameters`` (its kaiming-uniform
    with a = sqrt(5) has exactly this bound) for the kernel and the bias alike."""
    bound = 1.0 / float(fan_in) ** 0.5

    def init(key: jax.Array, shape: Sequence[int], dtype: Any = jnp.float32) -> jax.Array:
        return jax.random.uniform(key, shape, dtype, -bound, bound)

    return init


class MLP(nn.Module):
    """Dense layers with ``activation`` between them (``activate_final``: after the last one
    too), initialised as ``layer_init`` says."""

    features: Sequence[int]
    activate_final: bool = False
    activation: Activation = "relu"
    layer_init: Init = "flax"  # not ``init``: that is flax's Module.init

    @nn.compact
    def __call__(self, x: jnp.ndarray) -> jnp.ndarray:
        act = ACTIVATIONS[self.activation]
        for i, width in enumerate(self.features):
            if self.layer_init == "torch":
                uniform = _torch_uniform(x.shape[-1])
                layer = nn.Dense(width, kernel_init=uniform, bias_init=uniform, name=f"dense_{i}")
            else:
                layer = nn.Dense(width, name=f"dense_{i}")
            x = layer(x)
            if i < len(self.features) - 1 or self.activate_final:
                x = act(x)
        return x


def init_stacked(module: MLP, key: jax.Array, in_dim: int, n: int = 2) -> Any:
    """Parameters of ``n`` independent copies of ``module`` (twin critics, twin values), stacked
    on a leading axis."""
    dummy = jnp.zeros((1, in_dim))
    return jax.vmap(lambda k: module.init(k, dummy)["params"])(jax.random.split(key, n))


def apply_stacked(module: MLP, params: Any, x: jnp.ndarray) -> jnp.ndarray:
    """(n, ...) scalar outputs of every stacked copy on the same input."""
    return jax.vmap(lambda p: module.apply({"params": p}, x)[..., 0])(params)
