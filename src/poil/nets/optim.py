"""Optimiser pieces shared by the algorithms and the online RL experts: Adam with a traced
learning rate, and target networks."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import optax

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
