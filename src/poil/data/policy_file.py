"""The ``poil-policy/1`` file, poil's one policy format: every member's policy parameters and
what rebuilds the policy (``np.load(path, allow_pickle=False)``, plain arrays only). ``poil
train`` writes it into its run directory (at every checkpoint, and for each member's
best-evaluated policy: ``poil.training.run_dir.POLICY_FILES``) and ``poil export`` one member of
it; ``poil expert train`` writes its best actor so far and ``poil expert export`` its actor
(:mod:`poil.expert.export`). :mod:`poil.policy` loads, acts with and evaluates it;
:func:`as_expert` reads a Gaussian-MLP one as an expert (``poil collect --expert``).

* ``format`` = "poil-policy/1"; ``meta``: a JSON string with ``algo``, ``task``, ``env_id``,
  ``obs_dim``, ``act_dim``, ``config``, ``members`` (each member's seed and hyper-parameters),
  ``which`` ("last" or "best"), ``steps`` (each member's training step) and ``provenance``.
  ``trained_by`` says what ``config`` is: absent or "poil train", the run's ``TrainConfig``
  (``algo`` a registered algorithm; the config rebuilds the policy's shape and options);
  "poil expert train" (:data:`EXPERT_TRAINER`), the expert run's ``ExpertConfig`` (``algo``
  "td3" or "sac", trainers of no offline algorithm), and ``policy`` holds the actor's
  ``PolicySpec`` (``hidden``, ``head``, ``log_std_min``, ``log_std_max``, ``tanh_eps``,
  ``log_std``): the policy is ``poil.nets.policy.act`` on it;
* ``params/<path>``: every leaf of the policy parameters, nested dict keys joined by "/", with
  a leading member axis (one row per member; an exported file holds one). For the Gaussian
  heads these are ``params/net/Dense_i/{kernel,bias}`` (the last layer gives the mean and, with
  ``log_std="state"``, the log-std), ``params/obs_mean``, ``params/obs_std``,
  ``params/action_low``, ``params/action_high``; MCNN's memories travel as
  ``params/memory_observations`` and ``params/memory_actions``.
"""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from poil.data.dataset import DataError
from poil.data.expert_policy import ExpertPolicy
from poil.io import atomic_write_bytes, json_text

FORMAT = "poil-policy/1"
TRAINER = "poil train"
EXPERT_TRAINER = "poil expert train"
"""``meta["trained_by"]`` of an expert run's actor (see the module docstring)."""


def _flatten(tree: Any, prefix: str = "params") -> dict[str, np.ndarray]:
    if isinstance(tree, dict):
        out: dict[str, np.ndarray] = {}
        for k, v in tree.items():
            out.update(_flatten(v, f"{prefix}/{k}"))
        return out
    return {prefix: np.asarray(tree)}


def _unflatten(arrays: dict[str, np.ndarray]) -> dict[str, Any]:
    tree: dict[str, Any] = {}
    for key, value in arrays.items():
        parts = key.split("/")[1:]
        node = tree
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = value
    return tree


def save_policies(path: str | Path, params: Any, meta: dict[str, Any]) -> None:
    """Write stacked policy parameters (leading member axis) and ``meta`` atomically."""
    arrays = _flatten(params)
    arrays["format"] = np.asarray(FORMAT)
    arrays["meta"] = np.asarray(json_text(meta))
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write_bytes(Path(path), buf.getvalue())


def read_policies(path: str | Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """(stacked params, meta) of a ``poil-policy/1`` file; a DataError names what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: file not found")
    if not zipfile.is_zipfile(path):
        raise DataError(f"{path} is not a .npz archive (a {FORMAT} file: `poil export`)")
    try:
        with np.load(path, allow_pickle=False) as z:
            fmt = str(z["format"]) if "format" in z.files else None
            if fmt != FORMAT:
                raise DataError(f"{path}: field 'format': expected {FORMAT!r}, got {fmt!r}")
            meta = json.loads(str(z["meta"]))
            arrays = {k: z[k] for k in z.files if k.startswith("params/")}
    except DataError:
        raise
    except Exception as e:  # a damaged zip, a pickled array, broken JSON
        why = "it holds pickled objects, never loaded" if "pickle" in str(e) else e
        raise DataError(f"{path}: not a readable {FORMAT} file: {why}") from e
    for key in ("algo", "task", "obs_dim", "act_dim", "config", "members"):
        if key not in meta:
            raise DataError(f"{path}: field 'meta': missing key {key!r}")
    by = trained_by(meta)
    if by not in (TRAINER, EXPERT_TRAINER):
        raise DataError(
            f"{path}: field 'meta.trained_by': expected {TRAINER!r} or {EXPERT_TRAINER!r}, "
            f"got {by!r}"
        )
    if by == EXPERT_TRAINER and not isinstance(meta.get("policy"), dict):
        raise DataError(
            f"{path}: field 'meta.policy': expected the actor's PolicySpec (an object) in a "
            f"file trained by {EXPERT_TRAINER!r}, got {meta.get('policy')!r}"
        )
    if not arrays:
        raise DataError(f"{path}: no 'params/...' arrays")
    return _unflatten(arrays), meta


def trained_by(meta: dict[str, Any]) -> str:
    """What trained the policy: :data:`TRAINER` (files from before the field too) or
    :data:`EXPERT_TRAINER`."""
    return meta.get("trained_by", TRAINER)


def policy_record(meta: dict[str, Any]) -> dict[str, Any]:
    """The record holding the policy's shape and head fields (``hidden``, ``head``,
    ``log_std_min``, ``log_std_max``, ...): an expert actor's ``policy``, else the run's
    ``TrainConfig`` (``config``), which holds them under the same names."""
    return meta["policy"] if trained_by(meta) == EXPERT_TRAINER else meta["config"]


def _head_fields(path: Path, meta: dict[str, Any]) -> tuple[str, float, float]:
    """(head, log_std_min, log_std_max) of the policy, each checked."""
    record = policy_record(meta)
    where = "meta.policy" if trained_by(meta) == EXPERT_TRAINER else "meta.config"
    head = record.get("head")
    if head not in ("tanh", "gauss"):
        raise DataError(f"{path}: field '{where}.head': expected 'tanh' or 'gauss', got {head!r}")
    bounds = []
    for name in ("log_std_min", "log_std_max"):
        value = record.get(name)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise DataError(f"{path}: field '{where}.{name}': expected a number, got {value!r}")
        bounds.append(float(value))
    return head, bounds[0], bounds[1]


def _f64(x: np.ndarray) -> np.ndarray:
    return np.asarray(x, dtype=np.float64)


def as_expert(path: str | Path) -> ExpertPolicy:
    """A ``poil-policy/1`` file of one member as an expert that ``poil collect`` rolls out, a
    numpy forward pass of :func:`poil.nets.policy.act`: Gaussian-MLP policies of either head
    (``params/net/dense_i``, the record's ``activation`` between layers; the log-std is the
    last layer's second half with ``log_std="state"``, ``params/net/log_std`` with
    ``"vector"``). MCNN's memory-based policy is not one. A gauss head's noise is in
    normalised units, so its log-std is shifted by log((high - low) / 2) (equal ranges
    only)."""
    path = Path(path)
    params, meta = read_policies(path)
    net = params.get("net")
    layers_of = (
        {k: v for k, v in net.items() if isinstance(v, dict)} if isinstance(net, dict) else {}
    )
    if meta["algo"] == "mcnn" or not layers_of:
        raise DataError(
            f"{path}: a {meta['algo']} policy: `poil collect --expert` rolls out Gaussian-MLP "
            "policies only (evaluate this one with `poil eval --policy`)"
        )
    if len(meta["members"]) != 1:
        raise DataError(f"{path}: {len(meta['members'])} members: export one with `poil export`")
    head, log_std_min, log_std_max = _head_fields(path, meta)
    names = sorted(layers_of, key=lambda k: int(k.rsplit("_", 1)[1]))
    layers = [(_f64(layers_of[n]["kernel"][0]), _f64(layers_of[n]["bias"][0])) for n in names]
    act_dim = int(meta["act_dim"])
    log_std_head, log_std = None, None
    if "log_std" in net:  # log_std="vector": one learned vector beside the layers
        log_std = np.clip(_f64(net["log_std"][0]), log_std_min, log_std_max)
    else:  # log_std="state": the last layer's second half
        W, b = layers[-1]
        log_std_head = (W[:, act_dim:], b[act_dim:])
        layers[-1] = (W[:, :act_dim], b[:act_dim])
    low, high = _f64(params["action_low"][0]), _f64(params["action_high"][0])
    squash = head == "tanh"
    bounds = (log_std_min, log_std_max)
    if not squash:  # the expert adds noise in environment units: the std scales with the bounds
        half = (high - low) / 2
        if not np.allclose(half, half[0]):
            raise DataError(
                f"{path}: a gauss-head policy with unequal action ranges: not an "
                "expert `poil collect` can sample"
            )
        shift = float(np.log(half[0]))
        bounds = (bounds[0] + shift, bounds[1] + shift)
        if log_std_head is not None:
            log_std_head = (log_std_head[0], log_std_head[1] + shift)
        else:
            log_std = log_std + shift
    return ExpertPolicy(
        path=str(path),
        kind=FORMAT,
        obs_dim=int(meta["obs_dim"]),
        act_dim=act_dim,
        layers=tuple(layers),
        activation=policy_record(meta).get("activation", "relu"),  # files before the field: relu
        in_shift=_f64(params["obs_mean"][0]),
        in_scale=_f64(params["obs_std"][0]),
        out_shift=np.zeros(act_dim) if squash else (high + low) / 2,
        out_scale=np.ones(act_dim) if squash else (high - low) / 2,
        action_low=low,
        action_high=high,
        squash=squash,
        log_std=log_std,
        log_std_head=log_std_head,
        log_std_bounds=bounds,
        variant=f"poil-policy ({meta['algo']})",
    )
