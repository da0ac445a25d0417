"""Expert files the tests make themselves: tiny synthetic npz files in the layouts the experts
folder documents (Berkeley hw1, TQC, DAPG), and an experts folder holding the embedded Hopper
expert (what ``poil reproduce --experts`` reads)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from poil import embedded


def berkeley_arrays(obs_dim=11, act_dim=3, hidden=8, seed=0, scale=0.3, bound=1.0) -> dict:
    """The Berkeley hw1 layout of shared/experts/mujoco/README.md: W (in, out), tanh, linear."""
    rng = np.random.default_rng(seed)
    sizes = [obs_dim, hidden, hidden, act_dim]
    z = {"n_layers": np.array(3)}
    for i in range(3):
        z[f"W{i}"] = (rng.normal(size=(sizes[i], sizes[i + 1])) * scale).astype(np.float32)
        z[f"b{i}"] = (rng.normal(size=sizes[i + 1]) * 0.1).astype(np.float32)
    z.update(
        obs_mean=rng.normal(size=obs_dim),
        obs_std=rng.uniform(0.5, 2.0, size=obs_dim),
        action_low=np.full(act_dim, -bound, np.float32),
        action_high=np.full(act_dim, bound, np.float32),
        hidden_activation=np.array("tanh"),
        output_activation=np.array("identity"),
        logstd_const=np.array([-1.0, -0.5, -2.0][:act_dim], np.float32),
        forward_pass=np.array("x = (obs - obs_mean) / obs_std; ..."),
        env=np.array("synthetic"),
        source=np.array("test"),
    )
    return z


def tqc_arrays(obs_dim=5, act_dim=2, hidden=6, seed=1) -> dict:
    """The TQC layout: relu hidden layers, tanh output, a log-std head on the last hidden layer."""
    z = berkeley_arrays(obs_dim, act_dim, hidden, seed)
    del z["logstd_const"]
    rng = np.random.default_rng(seed + 10)
    z.update(
        obs_mean=np.zeros(obs_dim),
        obs_std=np.ones(obs_dim),
        hidden_activation=np.array("relu"),
        output_activation=np.array("tanh"),
        W_logstd=(rng.normal(size=(hidden, act_dim)) * 0.1).astype(np.float32),
        b_logstd=np.array([-1.5, 5.0][:act_dim], np.float32),  # 5.0 is clipped to 2
    )
    return z


def dapg_arrays(obs_dim=6, act_dim=3, hidden=4, seed=2, log_std=-3.0) -> dict:
    """The DAPG layout of shared/experts/adroit/README.md: W (out, in), in/out normalisation."""
    rng = np.random.default_rng(seed)
    sizes = [obs_dim, hidden, hidden, act_dim]
    z = {"n_layers": np.array(3)}
    for i in range(3):
        z[f"W{i}"] = (rng.normal(size=(sizes[i + 1], sizes[i])) * 0.3).astype(np.float32)
        z[f"b{i}"] = (rng.normal(size=sizes[i + 1]) * 0.1).astype(np.float32)
    z.update(
        in_shift=rng.normal(size=obs_dim).astype(np.float32),
        in_scale=rng.uniform(0.5, 2.0, size=obs_dim).astype(np.float32),
        out_shift=(rng.normal(size=act_dim) * 0.1).astype(np.float32),
        out_scale=rng.uniform(0.2, 0.5, size=act_dim).astype(np.float32),
        log_std=np.full(act_dim, log_std),
        log_std_param=np.full(act_dim, log_std, np.float32),
        forward_pass=np.array('{"format": "dapg-mlp-npz/1"}'),
        meta_json=np.array("{}"),
    )
    return z


def write(path: Path, arrays: dict) -> str:
    np.savez(path, **arrays)
    return str(path)


def hopper_experts(base: Path) -> Path:
    """``base/experts``, holding the embedded Hopper expert as ``mujoco/hopper.npz`` (where
    the experiments' ``DataSpec("mujoco/hopper.npz", ...)`` look for it)."""
    experts = base / "experts"
    (experts / "mujoco").mkdir(parents=True, exist_ok=True)
    shutil.copy(embedded.expert_path("hopper"), experts / "mujoco" / "hopper.npz")
    return experts
