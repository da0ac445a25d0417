"""The results store: tidy rows, one per (cell, seed, step, metric), as CSV (pandas/polars read it).

Columns: experiment, scale, method, task, dataset, selection, seed, hparams (JSON), step, metric,
value. Metrics: ``return`` and ``score`` (mean over the evaluation's episodes) at every evaluated
step, and ``last10_return`` / ``last10_score`` (the headline, step = the final step) per seed:
the summary's ``last_k_return`` / ``last_k_score``, the mean over the last ``last_k`` (up to 10)
evaluations, under the names stores have always had.
"""

from __future__ import annotations

import csv
import io
import json
from collections import defaultdict
from pathlib import Path
from typing import Any

from poil.io import atomic_write_text
from poil.reproduce.experiments import Cell, Experiment, Group
from poil.training.run_dir import RunDir

COLUMNS = (
    "experiment",
    "scale",
    "method",
    "task",
    "dataset",
    "selection",
    "seed",
    "hparams",
    "step",
    "metric",
    "value",
)


def cell_for(group: Group, hparams: dict[str, float]) -> Cell | None:
    """The cell of ``group`` that a member with these hyper-parameters stands for."""
    for cell in group.cells:
        if all(abs(hparams.get(k, float("nan")) - v) < 1e-9 for k, v in cell.hparams):
            return cell
    return None


def group_rows(exp: Experiment, scale: str, group: Group, run_dir: Path) -> list[dict[str, Any]]:
    """Rows of one finished group's run directory (none if it has not finished)."""
    run = RunDir(run_dir)
    if not run.is_finished():
        return []
    record = run.record()
    members = record["members"]
    cells = [cell_for(group, m["hparams"]) for m in members]
    per_step: dict[tuple[int, int], dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for row in run.eval_rows():
        key = (int(row["member"]), int(row["step"]))
        per_step[key]["return"].append(float(row["return"]))
        if row.get("score") not in (None, ""):
            per_step[key]["score"].append(float(row["score"]))
    rows: list[dict[str, Any]] = []

    def add(member: int, step: int, metric: str, value: float) -> None:
        cell = cells[member]
        if cell is None:
            return
        rows.append(
            {
                "experiment": exp.name,
                "scale": scale,
                "method": cell.method,
                "task": cell.task,
                "dataset": cell.data.dataset_id,
                "selection": cell.selection,
                "seed": members[member]["seed"],
                "hparams": json.dumps(members[member]["hparams"], sort_keys=True),
                "step": step,
                "metric": metric,
                "value": value,
            }
        )

    for (member, step), metrics in sorted(per_step.items()):
        for metric, values in metrics.items():
            add(member, step, metric, sum(values) / len(values))
    summary = run.read_summary()  # an older summary's last10_* keys read as last_k_*
    final = max(step for _, step in per_step) if per_step else 0
    for m in summary["members"]:
        # The store's metric names are a frozen file format: the headline stays "last10_*".
        add(m["member"], final, "last10_return", m["last_k_return"])
        if m.get("last_k_score") is not None:
            add(m["member"], final, "last10_score", m["last_k_score"])
    return rows


STORE_FILE = "results.csv"


def store_dir(results: str | Path, experiment: str, scale: str) -> Path:
    """The folder of an experiment's store, its provenance, tables and plots:
    ``results/<experiment>/<scale>``."""
    return Path(results) / experiment / scale


def store_path(results: str | Path, experiment: str, scale: str) -> Path:
    """Where an experiment's store lives: ``results/<experiment>/<scale>/results.csv``."""
    return store_dir(results, experiment, scale) / STORE_FILE


class NoStoreError(FileNotFoundError):
    """An experiment at a scale has no results store yet."""


def require_store(results: str | Path, experiment: str, scale: str) -> Path:
    """The store's path, or a ``NoStoreError`` naming it and the command that writes it."""
    path = store_path(results, experiment, scale)
    if not path.is_file():
        raise NoStoreError(
            f"no results store {path} for {experiment} at scale {scale} "
            f"(`poil reproduce {experiment} --scale {scale}` writes it; --results DIR if it is "
            "elsewhere)"
        )
    return path


def write_store(path: Path, rows: list[dict[str, Any]]) -> None:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=COLUMNS)
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_text(Path(path), buf.getvalue())


def read_store(path: Path) -> list[dict[str, Any]]:
    with open(path) as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        r["seed"], r["step"], r["value"] = int(r["seed"]), int(r["step"]), float(r["value"])
    return rows
