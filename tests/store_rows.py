"""Results-store rows the tests write themselves."""

from __future__ import annotations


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
