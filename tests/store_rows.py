"""Results-store rows the tests write themselves."""

from __future__ import annotations

from pathlib import Path

from poil.reproduce.store import write_store


def store_row(**fields) -> dict:
    """A results-store row (``poil.reproduce.store.COLUMNS``): BC's last-10 return on Table 1's
    Hopper slice at full scale, seed 0, with ``fields`` changed."""
    return {
        "experiment": "table1",
        "scale": "full",
        "method": "BC",
        "task": "hopper",
        "dataset": "d",
        "selection": "traj1",
        "seed": 0,
        "hparams": "{}",
        "step": 100000,
        "metric": "last10_return",
        "value": 0.0,
        **fields,
    }


def row_key(r: dict) -> tuple:
    """What names a row of a store the tests' tiny experiment wrote: method, seed, step, metric."""
    return (r["method"], r["seed"], r["step"], r["metric"])


def score_rows(method: str, task: str, values: list[float]) -> list[dict]:
    """Store rows of one method's last-10 normalised scores on one task slice."""
    return [
        {
            "metric": "last10_score",
            "method": method,
            "task": task,
            "selection": "traj=1",
            "value": v,
        }
        for v in values
    ]


def write_scores(
    results: Path, experiment: str, scale: str, scores: list[dict], dataset="d"
) -> None:
    """``score_rows`` written as ``experiment``'s store at ``scale`` under ``results``, one seed
    a row."""
    rows = [
        {
            "experiment": experiment,
            "scale": scale,
            "dataset": dataset,
            "seed": i,
            "hparams": "{}",
            "step": 100000,
            **r,
        }
        for i, r in enumerate(scores)
    ]
    write_store(results / experiment / scale / "results.csv", rows)
