"""The types every layer passes around: a batch of arrays, an update's metrics, and what an
algorithm's ``init`` needs from the data."""

from __future__ import annotations

from typing import Any, NamedTuple

import jax.numpy as jnp

Batch = dict[str, jnp.ndarray]
Metrics = dict[str, jnp.ndarray]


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
