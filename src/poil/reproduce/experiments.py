"""Every experiment by name: the paper's and their twins (:mod:`~poil.reproduce.paper_experiments`)
the readings study (:mod:`~poil.reproduce.readings`) and the experiments under a reading
(:mod:`~poil.reproduce.under_reading`), with the experiment model
(:mod:`~poil.reproduce.model`) and the experiments' building blocks re-exported, so that
``poil.reproduce.experiments`` is the one module a caller imports."""

from __future__ import annotations

from poil.reproduce import paper_experiments, readings, under_reading
from poil.reproduce.model import (
    HEAD_SEP,
    SCALES,
    Cell,
    DataSpec,
    Experiment,
    Group,
    Scale,
    groups,
    head_comparisons,
    hp_items,
    one_row_per_run,
    opt_items,
    paper_method,
    with_head,
)
from poil.reproduce.paper_experiments import (
    ADROIT,
    MUJOCO,
    MUJOCO_TQC,
    PREFERENCE_METHODS,
    TABLE1_METHODS,
)
from poil.reproduce.readings import (
    CHOSEN_READING,
    READING_BY_NAME,
    READING_VARIANTS,
    READINGS,
    Reading,
)
from poil.reproduce.under_reading import MEAN_DETACHED_VARIANTS, STOPPED_NEGATIVE

__all__ = [
    "ADROIT",
    "CHOSEN_READING",
    "EXPERIMENTS",
    "HEAD_SEP",
    "MEAN_DETACHED_VARIANTS",
    "MUJOCO",
    "MUJOCO_TQC",
    "PREFERENCE_METHODS",
    "READINGS",
    "READING_BY_NAME",
    "READING_VARIANTS",
    "SCALES",
    "STOPPED_NEGATIVE",
    "TABLE1_METHODS",
    "Cell",
    "DataSpec",
    "Experiment",
    "Group",
    "Reading",
    "Scale",
    "UnknownExperimentError",
    "get_experiment",
    "groups",
    "head_comparisons",
    "hp_items",
    "one_row_per_run",
    "opt_items",
    "paper_method",
    "with_head",
]

EXPERIMENTS: dict[str, Experiment] = {
    e.name: e
    for module in (paper_experiments, readings, under_reading)
    for e in module.experiments()
}


class UnknownExperimentError(ValueError):
    pass


def get_experiment(name: str) -> Experiment:
    if name not in EXPERIMENTS:
        raise UnknownExperimentError(
            f"unknown experiment {name!r}: expected one of {sorted(EXPERIMENTS)}"
        )
    return EXPERIMENTS[name]
