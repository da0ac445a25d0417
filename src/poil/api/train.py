"""``poil.train``: one call from demonstrations to a trained, evaluated :class:`~poil.api.run.Run`.

Builds the run's :class:`~poil.training.config.TrainConfig` from keyword arguments, the run
settings and the algorithm's own parameter names (``bc_weight``, or the name run records give it,
``lam``) in one list, a value or a list per hyper-parameter (a list makes members of one
program), and trains it with :func:`poil.training.run.train`: the command line's ``poil train``
does the same with flags.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from poil.api.run import Run
from poil.data.dataset import ExpertDataset
from poil.training.config import RunSettings, TrainConfig
from poil.validation import ConfigError, python_spelling

SETTINGS = frozenset(f.name for f in dataclasses.fields(RunSettings)) - {"task", "dataset"}
"""The run settings ``poil.train`` takes as keywords (``steps``, ``seeds``, ``traj``...)."""


def train(
    algo: str,
    dataset: str | Path | ExpertDataset,
    *,
    task: str | None = None,
    out: str | Path | None = None,
    reading: str | None = None,
    resume: bool = False,
    progress: bool = True,
    log: str = "none",
    **params: Any,
) -> Run:
    """Train ``algo`` on ``dataset`` and return the run.

    ``dataset``: a path (Minari dataset directory, D4RL-layout .hdf5, poil .npz), a Minari id,
    ``"embedded:hopper"``, or an :class:`ExpertDataset` in memory. ``task``: the environment it
    is evaluated in (default: the one a Minari dataset or the embedded set records; a file or an
    in-memory dataset needs it). ``params``: run settings (``steps``, ``seeds``, ``traj``,
    ``demos``, ``head``, ``hidden``, ``init``, ``eval_every``, ...: ``poil train --help``, with
    ``_`` for ``-``) and the algorithm's parameters by its own names or their record names (POIL's
    ``bc_weight`` is ``lam``); a hyper-parameter takes one value or a list (each value a member,
    times ``seeds``). ``reading``: the fields of a reading of the paper's unstated choices
    (``"H1ε"``: docs/usage.md, "Readings"). ``out``: the run directory (default
    ``runs/<algo>_<task>_<selection>_<hash>``); ``resume`` continues it. Unset settings take
    ``poil train``'s defaults. Bad arguments raise ``ConfigError`` naming them as keywords.
    """
    with python_spelling():
        cfg = config(algo, dataset, task=task, reading=reading, **params)
        from poil.training.run import train as run_training

        data = dataset if isinstance(dataset, ExpertDataset) else None
        path = Path(out) if out is not None else cfg.default_run_dir()
        run_training(cfg, path, resume=resume, progress=progress, log=log, data=data)
    return Run(path)


def config(
    algo: str,
    dataset: str | Path | ExpertDataset,
    *,
    task: str | None = None,
    reading: str | None = None,
    **params: Any,
) -> TrainConfig:
    """The validated config :func:`train` trains (same arguments, nothing run or written)."""
    with python_spelling():
        if algo not in _algorithms():
            from poil.algos.params import params_of

            params_of(algo)  # the error naming the algorithms
        own_cls = _algorithms()[algo]
        settings = {k: v for k, v in params.items() if k in SETTINGS}
        own: dict[str, Any] = {}
        for name, value in params.items():
            if name in SETTINGS:
                continue
            field = name if name in own_cls.declared() else own_cls.own_name(name)
            own[field] = _values(value) if own_cls.declared()[field].traced else value
        if "hidden" in settings:
            settings["hidden"] = tuple(settings["hidden"])
        cfg = TrainConfig.build(
            algo=algo,
            task=task if task is not None else task_of(dataset),
            dataset=_dataset_name(dataset),
            **settings,
            **own,
        )
        if reading is not None:
            from poil.api.readings import with_reading

            cfg = with_reading(cfg, reading)
        return cfg.validate()


def _algorithms() -> dict[str, Any]:
    from poil.algos.params import PARAMS

    return PARAMS


def _values(value: Any) -> tuple[float, ...]:
    """A hyper-parameter's values: one number or a sequence of them."""
    if isinstance(value, str) or not isinstance(value, Sequence):
        return (value,)
    return tuple(value)


def _dataset_name(dataset: str | Path | ExpertDataset) -> str:
    """What the run records as its data: the path or id, or an in-memory set's source and
    selection (its content is recorded too: ``ExpertDataset.digest``)."""
    if isinstance(dataset, ExpertDataset):
        return (
            dataset.source
            if dataset.selection == "all"
            else (f"{dataset.source} [{dataset.selection}]")
        )
    return str(dataset)


def task_of(dataset: str | Path | ExpertDataset) -> str:
    """The task a dataset says it was made in: the embedded set's card, a Minari dataset's
    environment; else ``ConfigError`` asking for ``task=``."""
    name = _dataset_name(dataset)
    if isinstance(dataset, str) and dataset.startswith("embedded:"):
        from poil import embedded

        return embedded.card(dataset.split(":", 1)[1])["task"]
    if not isinstance(dataset, ExpertDataset):
        from poil.data.dataset import DataError
        from poil.data.loaders import minari_dataset_dir

        try:
            meta = minari_dataset_dir(str(dataset)) / "data" / "metadata.json"
            env_id = json.loads(json.loads(meta.read_text())["env_spec"])["id"]
        except (DataError, OSError, KeyError, ValueError, TypeError):
            env_id = None
        if env_id:
            return env_id
    raise ConfigError(
        f"task= is required for {name}: only a Minari dataset or the embedded set records the "
        "environment it was made in (e.g. task='hopper')"
    )
