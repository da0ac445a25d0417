"""An expert run's actor as a ``poil-policy/1`` file (:mod:`poil.data.policy_file`), the format
``poil export`` writes: one member, so that ``poil eval --policy``, ``poil.load_policy`` and
``poil collect --expert`` read it.

TD3 and SAC are no registered offline algorithm: the file says ``trained_by`` "poil expert
train", its ``algo`` is "td3" or "sac", its ``config`` the run's ``ExpertConfig`` and its
``policy`` the actor's ``PolicySpec`` (a tanh head; ``poil.nets.policy.act`` on it is the
actor). Its one member is the run's seed, with no traced hyper-parameters (the learning rate is
in the config).

Actors that ``poil expert export`` wrote before are ``poil-actor/1`` files
(:data:`poil.data.expert_files.POIL_ACTOR`, still read): :func:`actor_params` turns one back
into the actor's parameters, so an old run's best actor exports in the new format.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import jax
import numpy as np

from poil.data.dataset import DataError
from poil.data.expert_files import POIL_ACTOR, load_expert
from poil.data.policy_file import EXPERT_TRAINER, save_policies
from poil.envs.tasks import get_task
from poil.expert.config import ExpertConfig
from poil.nets.policy import PolicyParams, PolicySpec


def export_actor(
    cfg: ExpertConfig,
    spec: PolicySpec,
    params: PolicyParams,
    path: str | Path,
    *,
    which: str = "last",
    step: int | None = None,
    provenance: dict[str, Any] | None = None,
    exported_from: str | None = None,
) -> Path:
    """Write one actor's parameters (no member axis) as a ``poil-policy/1`` file of one member:
    ``which`` ("best" or "last") actor of the run ``cfg`` at ``step``."""
    if spec.hidden != tuple(cfg.hidden):
        raise ValueError(f"actor spec: hidden {spec.hidden}, the run's config {cfg.hidden}")
    meta: dict[str, Any] = {
        "algo": cfg.algo,
        "trained_by": EXPERT_TRAINER,
        "task": cfg.task,
        "env_id": get_task(cfg.task).env_id,
        "obs_dim": spec.obs_dim,
        "act_dim": spec.act_dim,
        "config": dataclasses.asdict(cfg),
        "policy": dataclasses.asdict(spec),
        "members": [{"seed": cfg.seed, "hparams": {}}],
        "which": which,
        "steps": [step],
        "provenance": provenance or {},
    }
    if exported_from is not None:
        meta["exported_from"] = exported_from
    stacked = jax.tree.map(lambda x: np.asarray(x)[None], params)
    save_policies(path, stacked, meta)
    return Path(path)


def actor_params(path: str | Path, spec: PolicySpec) -> PolicyParams:
    """The parameters of the actor in a ``poil-actor/1`` file, for the actor ``spec``: the
    layers ``dense_i``, the last one's kernel and bias followed by the log-std head's, as the
    actor held them (the file stored them in float32, the statistics in float64 of float32)."""
    expert = load_expert(path)
    if expert.kind != POIL_ACTOR:
        raise DataError(f"{path}: field 'format': expected {POIL_ACTOR!r}, got {expert.kind!r}")
    if (expert.obs_dim, expert.act_dim) != (spec.obs_dim, spec.act_dim) or len(
        expert.layers
    ) != len(spec.hidden) + 1:
        raise DataError(
            f"{path}: actor shape: expected obs_dim {spec.obs_dim} / act_dim {spec.act_dim} "
            f"with hidden {spec.hidden}, got {expert.obs_dim} / {expert.act_dim} with "
            f"{len(expert.layers) - 1} hidden layers"
        )
    if expert.squash != (spec.head == "tanh") or expert.log_std_head is None:
        raise DataError(f"{path}: field 'head': expected {spec.head!r} with a log-std head")
    if expert.log_std_bounds != (spec.log_std_min, spec.log_std_max):
        raise DataError(
            f"{path}: fields 'log_std_min'/'log_std_max': expected {spec.log_std_min} / "
            f"{spec.log_std_max} (the actor's), got {expert.log_std_bounds}"
        )
    net = {}
    for i, (W, b) in enumerate(expert.layers):
        if i == len(expert.layers) - 1:
            W = np.concatenate([W, expert.log_std_head[0]], axis=1)
            b = np.concatenate([b, expert.log_std_head[1]])
        net[f"dense_{i}"] = {"kernel": W.astype(np.float32), "bias": b.astype(np.float32)}
    return {
        "net": net,
        "obs_mean": expert.in_shift.astype(np.float32),
        "obs_std": expert.in_scale.astype(np.float32),
        "action_low": expert.action_low.astype(np.float32),
        "action_high": expert.action_high.astype(np.float32),
    }
