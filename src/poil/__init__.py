"""poil: Preference Optimization for Imitation Learning, and its baselines, in JAX.

The Python API (docs/python.md): ``poil.train(algo, dataset, ...)`` -> a ``Run``;
``poil.load_run``, ``poil.compare``, ``poil.plot``; ``poil.load_dataset``; ``poil.load_policy``
(a trained policy from a run directory or an exported file). Nothing heavy is imported with the
package itself: each name is looked up when first used.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

__version__ = "0.1.0"

_NAMES = {
    "train": "poil.api",
    "Run": "poil.api",
    "load_run": "poil.api",
    "compare": "poil.api",
    "plot": "poil.api",
    "load_dataset": "poil.data.loaders",
    "ExpertDataset": "poil.data.dataset",
    "load_policy": "poil.policy",
    "Policy": "poil.policy",
}
__all__ = sorted(_NAMES)


def __getattr__(name: str) -> Any:
    if name in _NAMES:
        value = getattr(import_module(_NAMES[name]), name)
        globals()[name] = value  # looked up once
        return value
    raise AttributeError(f"module 'poil' has no attribute {name!r}")
