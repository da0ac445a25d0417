"""The ``poil-policy/1`` file: every member's policy parameters and what rebuilds the policy
(``np.load(path, allow_pickle=False)``, plain arrays only). ``poil train`` writes it into its run
directory (at every checkpoint, and for each member's best-evaluated policy:
``poil.train.run_dir.POLICY_FILES``); :mod:`poil.policy` loads, acts with and exports it.

* ``format`` = "poil-policy/1"; ``meta``: a JSON string with ``algo``, ``task``, ``env_id``,
  ``obs_dim``, ``act_dim``, ``config`` (the run's ``TrainConfig``, which rebuilds the policy's
  shape and options), ``members`` (each member's seed and hyper-parameters), ``which`` ("last"
  or "best"), ``steps`` (each member's training step) and ``provenance``;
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
from poil.io import atomic_write_bytes, json_text

FORMAT = "poil-policy/1"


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
    if not arrays:
        raise DataError(f"{path}: no 'params/...' arrays")
    return _unflatten(arrays), meta
