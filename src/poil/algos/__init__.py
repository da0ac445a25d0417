"""Registry of algorithms by name. The registry imports the algorithms (and JAX) on first use;
:mod:`poil.algos.params`, what the command line needs, stays light."""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING, Any

from poil.validation import did_you_mean

if TYPE_CHECKING:
    from poil.algos.base import Algorithm

_REGISTRY: dict[str, Algorithm] | None = None


def _registry() -> dict[str, Algorithm]:
    global _REGISTRY
    if _REGISTRY is None:
        from poil.algos import bc, iq_learn, mcnn, odice, poil, preference, valuedice

        _REGISTRY = {
            a.name: a
            for a in (
                bc.BC,
                bc.BC_MSE,
                bc.BC_ENT,
                poil.ALGORITHM,
                odice.ALGORITHM,
                iq_learn.ALGORITHM,
                mcnn.ALGORITHM,
                valuedice.ALGORITHM,
                preference.SIMPO,
                preference.SLIC_HF,
                preference.RRHF,
                preference.ORPO,
                preference.DPO,
            )
        }
    return _REGISTRY


def __getattr__(name: str) -> Any:
    if name == "REGISTRY":
        return _registry()
    raise AttributeError(f"module 'poil.algos' has no attribute {name!r}")


class UnknownAlgorithmError(ValueError):
    """Raised for an algorithm name that is not registered."""


def unknown_algorithm(name: str, known: Iterable[str]) -> UnknownAlgorithmError:
    """The error for an algorithm ``name`` that is not among ``known``."""
    return UnknownAlgorithmError(
        f"unknown algorithm {name!r}{did_you_mean(name, known)}: expected one of {sorted(known)}"
    )


def get_algorithm(name: str) -> Algorithm:
    registry = _registry()
    if name not in registry:
        raise unknown_algorithm(name, registry)
    return registry[name]
