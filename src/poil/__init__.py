"""poil: Preference Optimization for Imitation Learning, and its baselines, in JAX.

``poil.load_policy(path)`` loads a trained policy (a run directory or an exported file); the
rest lives in the subpackages. Nothing heavy is imported with the package itself.
"""

from __future__ import annotations

from typing import Any

__version__ = "0.1.0"
__all__ = ["load_policy", "Policy"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from poil import policy

        return getattr(policy, name)
    raise AttributeError(f"module 'poil' has no attribute {name!r}")
