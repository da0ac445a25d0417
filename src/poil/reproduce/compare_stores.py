"""``poil compare``: one method of one results store against methods of others, over the task
slices both have (IQM [95% CI] of each and P(A > B), as the tables' own comparisons).

A store's table compares only its own methods; the report's questions cross stores (POIL under
the chosen reading against Table 1's baselines, Table 3's columns against Table 2's). Each
method is named with its store, ``EXPERIMENT:SCALE:METHOD``, so that two stores holding the same
method name (the same groups shared between experiments) never pool their seeds.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from poil.reproduce.aggregate import LEVEL, compare, format_ci
from poil.reproduce.experiments import SCALES, get_experiment, one_row_per_run
from poil.reproduce.model import method_named
from poil.reproduce.store import read_store, require_store, store_path

METRICS = ("last10_score", "last10_return")


@dataclass(frozen=True)
class MethodRef:
    """A method of one store; ``method`` None means every method the store has."""

    experiment: str
    scale: str
    method: str | None

    @property
    def label(self) -> str:
        return f"{self.experiment}:{self.scale}:{self.method}"


def parse_ref(spec: str, *, whole_store: bool) -> MethodRef:
    """``EXPERIMENT:SCALE:METHOD`` (or ``EXPERIMENT:SCALE`` where ``whole_store``)."""
    parts = spec.split(":", 2)
    form = "EXPERIMENT:SCALE:METHOD" + (" or EXPERIMENT:SCALE" if whole_store else "")
    if len(parts) < 2 or (len(parts) == 2 and not whole_store) or not all(parts):
        raise ValueError(f"compare: {spec!r} is not {form} (e.g. 'table1:full:BC')")
    experiment, scale = parts[0], parts[1]
    get_experiment(experiment)
    if scale not in SCALES:
        raise ValueError(f"compare: scale {scale!r} in {spec!r}: expected one of {SCALES}")
    return MethodRef(experiment, scale, parts[2] if len(parts) == 3 else None)


def _store_rows(ref: MethodRef, results: Path) -> list[dict[str, Any]]:
    rows = read_store(require_store(results, ref.experiment, ref.scale))
    return one_row_per_run(rows, SCALES[ref.scale])  # a run counts once, however many cells


def _methods(rows: list[dict[str, Any]]) -> list[str]:
    return sorted({r["method"] for r in rows})


def _relabelled(ref: MethodRef, rows: list[dict[str, Any]], results: Path) -> list[dict]:
    """The store's rows of ``ref.method``, the method renamed to its qualified label."""
    method = method_named(ref.method, {r["method"] for r in rows})
    mine = [r for r in rows if r["method"] == method]
    if not mine:
        raise ValueError(
            f"compare: {store_path(results, ref.experiment, ref.scale)} has no method "
            f"{ref.method!r}: it has {_methods(rows)}"
        )
    return [{**r, "method": ref.label} for r in mine]


def compare_stores(
    a: str,
    others: list[str],
    results: str | Path = "results",
    metric: str = "last10_score",
    level: float = LEVEL,
) -> list[dict[str, Any]]:
    """``a`` (``EXPERIMENT:SCALE:METHOD``) against each of ``others`` (the same, or
    ``EXPERIMENT:SCALE`` for every method of that store but ``a`` itself): one entry per B,
    with ``slices`` (shared task slices), ``a_iqm``, ``b_iqm`` ((point, lo, hi)),
    ``p_a_better`` and its CI ``p_a_better_ci`` ((point, lo, hi)), every interval at ``level``
    (95% unless told); an entry with no shared slice has ``slices`` empty and nothing else.
    ``datasets_differ`` lists the shared slices whose two stores read different datasets."""
    if metric not in METRICS:
        raise ValueError(f"compare: metric {metric!r}: expected one of {METRICS}")
    results = Path(results)
    ref_a = parse_ref(a, whole_store=False)
    refs_b = [parse_ref(s, whole_store=True) for s in others]  # every spec checked first
    if not refs_b:
        raise ValueError("compare: name at least one method or store to compare against")
    rows_a = _relabelled(ref_a, _store_rows(ref_a, results), results)
    out = []
    for ref in refs_b:
        rows = _store_rows(ref, results)
        names = [ref.method] if ref.method is not None else _methods(rows)
        for name in names:
            ref_b = MethodRef(ref.experiment, ref.scale, name)
            if ref_b == ref_a:
                continue
            rows_b = _relabelled(ref_b, rows, results)
            e = compare(rows_a + rows_b, ref_a.label, ref_b.label, metric, level)
            entry: dict[str, Any] = {"a": ref_a.label, "b": ref_b.label, "slices": []}
            if e is not None:
                entry.update(
                    slices=e["slices"],
                    a_iqm=e["reference_iqm"],
                    b_iqm=e["iqm"],
                    p_a_better=e["p_reference_better"],
                    p_a_better_ci=e["p_reference_better_ci"],
                    datasets_differ=_datasets_differ(rows_a, rows_b, e["slices"]),
                )
            out.append(entry)
    return out


def _datasets_differ(a: list[dict], b: list[dict], slices: list[tuple]) -> list[tuple]:
    def datasets(rows):
        found: dict[tuple, set] = {}
        for r in rows:
            found.setdefault((r["task"], r["selection"]), set()).add(r["dataset"])
        return found

    da, db = datasets(a), datasets(b)
    return [s for s in slices if da.get(s) != db.get(s)]


def compare_lines(entries: list[dict[str, Any]], metric: str = "last10_score") -> list[str]:
    """The entries as a markdown table (one row per B), with a note per differing dataset."""
    if not entries:
        return []
    a = entries[0]["a"]
    lines = [
        f"{a} against each method, over the task slices both have ({metric}, IQM [95% CI]):",
        "",
        "| B | slices | A's IQM | B's IQM | P(A > B) |",
        "|---|---|---|---|---|",
    ]
    notes = []
    for e in entries:
        if not e["slices"]:
            lines.append(f"| {e['b']} | 0 | — | — | — |")
            continue
        lines.append(
            f"| {e['b']} | {len(e['slices'])} | {format_ci(e['a_iqm'])} | "
            f"{format_ci(e['b_iqm'])} | {e['p_a_better']:.2f} |"
        )
        if e["datasets_differ"]:
            shown = ", ".join("/".join(s) for s in e["datasets_differ"])
            notes.append(f"Note: {e['b']} read other datasets than A on {shown}.")
    return lines + ([""] + notes if notes else [])
