"""Whole-state checkpoints: every leaf of a pytree plus JSON metadata in one atomic npz. JAX is
imported only inside the functions, so that importing this module stays cheap."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from poil.io import atomic_write_bytes

_META = "__meta__"


def _named_leaves(tree: Any) -> list[tuple[str, Any]]:
    import jax

    flat, _ = jax.tree_util.tree_flatten_with_path(tree)
    return [(jax.tree_util.keystr(p), leaf) for p, leaf in flat]


def save_checkpoint(path: Path, tree: Any, meta: dict[str, Any]) -> None:
    """Save ``tree``'s leaves (fetched to host) and ``meta`` (JSON-serialisable) atomically."""
    import io

    arrays = {
        f"leaf_{i:05d}{name}": np.asarray(leaf)
        for i, (name, leaf) in enumerate(_named_leaves(tree))
    }
    arrays[_META] = np.asarray(json.dumps(meta))
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


def load_checkpoint(path: Path, template: Any) -> tuple[Any, dict[str, Any]]:
    """Restore a tree shaped like ``template`` and its metadata; mismatches raise ValueError."""
    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(str(z[_META]))
        names = sorted(k for k in z.files if k != _META)
        expected = _named_leaves(template)
        if len(names) != len(expected):
            raise ValueError(f"{path}: expected {len(expected)} arrays, found {len(names)}")
        leaves = []
        for stored, (name, ref) in zip(names, expected, strict=True):
            value = z[stored]
            if not stored.endswith(name) or value.shape != np.shape(ref):
                raise ValueError(
                    f"{path}: array {stored!r} does not match {name!r} with shape {np.shape(ref)}"
                )
            leaves.append(value)
    import jax

    treedef = jax.tree_util.tree_structure(template)
    return jax.tree_util.tree_unflatten(treedef, leaves), meta
