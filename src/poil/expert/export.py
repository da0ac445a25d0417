"""Writing poil's own actor file, ``poil-actor/1`` (:func:`poil.data.expert_files.load_expert`
reads it): a trained policy as plain arrays (no pickles).

Keys: ``format`` = "poil-actor/1"; ``head`` ("tanh" | "gauss"); ``n_layers`` L;
``W0..W{L-1}`` (in, out) and ``b0..b{L-1}``, the last layer giving the Gaussian mean;
``W_logstd``, ``b_logstd`` on the last hidden layer and ``log_std_min``/``log_std_max``;
``obs_mean``, ``obs_std``; ``action_low``, ``action_high``. Forward pass:

    h = (obs - obs_mean) / obs_std;  h = relu(h @ W_i + b_i) for i < L-1;  u = h @ W_{L-1} + b_{L-1}
    tanh head:  action = low + (tanh(u) + 1) / 2 * (high - low)
    gauss head: action = clip(low + (u + 1) / 2 * (high - low), low, high)
    log_std = clip(h @ W_logstd + b_logstd, log_std_min, log_std_max)   (sampling: u + std * noise)
"""

from __future__ import annotations

import io
from pathlib import Path

import jax
import numpy as np

from poil.data.expert_files import POIL_ACTOR as FORMAT
from poil.io import atomic_write_bytes
from poil.nets.policy import PolicyParams, PolicySpec


def export_actor(spec: PolicySpec, params: PolicyParams, path: str | Path) -> None:
    """Write one member's policy parameters (no member axis) in the ``poil-actor/1`` format."""
    params = jax.tree.map(np.asarray, params)
    net = params["net"]
    names = sorted(net, key=lambda k: int(k.rsplit("_", 1)[1]))
    arrays: dict[str, np.ndarray] = {}
    for i, name in enumerate(names):
        W, b = net[name]["kernel"].astype(np.float32), net[name]["bias"].astype(np.float32)
        if i == len(names) - 1:
            A = spec.act_dim
            arrays["W_logstd"], arrays["b_logstd"] = W[:, A:], b[A:]
            W, b = W[:, :A], b[:A]
        arrays[f"W{i}"], arrays[f"b{i}"] = W, b
    low, high = params["action_low"], params["action_high"]
    if spec.head == "gauss" and not np.allclose(high - low, 2.0):
        raise ValueError("gauss-head export needs action bounds of width 2 (std is not rescaled)")
    arrays.update(
        format=np.asarray(FORMAT),
        head=np.asarray(spec.head),
        n_layers=np.asarray(len(names)),
        hidden_activation=np.asarray("relu"),
        log_std_min=np.asarray(spec.log_std_min),
        log_std_max=np.asarray(spec.log_std_max),
        obs_mean=params["obs_mean"].astype(np.float64),
        obs_std=params["obs_std"].astype(np.float64),
        action_low=low.astype(np.float32),
        action_high=high.astype(np.float32),
    )
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write_bytes(Path(path), buf.getvalue())
