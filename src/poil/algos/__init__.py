"""Registry of algorithms by name."""

from __future__ import annotations

from poil.algos import bc, iq_learn, mcnn, odice, poil, preference, valuedice
from poil.algos.base import Algorithm

REGISTRY: dict[str, Algorithm] = {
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


class UnknownAlgorithmError(ValueError):
    """Raised for an algorithm name that is not registered."""


def get_algorithm(name: str) -> Algorithm:
    if name not in REGISTRY:
        raise UnknownAlgorithmError(
            f"unknown algorithm {name!r}: expected one of {sorted(REGISTRY)}"
        )
    return REGISTRY[name]
