"""Multi-layer perceptrons (flax.linen)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp


class MLP(nn.Module):
    """Dense layers with ReLU between them; ``activate_final`` puts one after the last layer too."""

    features: Sequence[int]
    activate_final: bool = False

    @nn.compact
    def __call__(self, x: jnp.ndarray) -> jnp.ndarray:
        for i, width in enumerate(self.features):
            x = nn.Dense(width, name=f"dense_{i}")(x)
            if i < len(self.features) - 1 or self.activate_final:
                x = nn.relu(x)
        return x


def init_stacked(module: MLP, key: jax.Array, in_dim: int, n: int = 2) -> Any:
    """Parameters of ``n`` independent copies of ``module`` (twin critics, twin values), stacked
    on a leading axis."""
    dummy = jnp.zeros((1, in_dim))
    return jax.vmap(lambda k: module.init(k, dummy)["params"])(jax.random.split(key, n))


def apply_stacked(module: MLP, params: Any, x: jnp.ndarray) -> jnp.ndarray:
    """(n, ...) scalar outputs of every stacked copy on the same input."""
    return jax.vmap(lambda p: module.apply({"params": p}, x)[..., 0])(params)
