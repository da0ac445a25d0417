"""``poil table``: an experiment's store as a markdown table in the paper's layout, with the
paper's numbers beside ours, and the same as CSV.

Each entry is the last-10 return, mean ± population std over seeds; in each row the best of ours
is bold and the second underlined (as the paper marks its tables).
"""

from __future__ import annotations

import csv
import io
import json
import statistics
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from poil.devices import ONE_CORE, recorded_layout
from poil.io import atomic_write_text
from poil.reproduce.aggregate import aggregates, compare, format_ci, pairwise
from poil.reproduce.experiments import (
    HEAD_SEP,
    SCALES,
    Experiment,
    get_experiment,
    one_row_per_run,
    paper_method,
)
from poil.reproduce.paper import paper_lookup, paper_task
from poil.reproduce.store import read_store, store_dir, store_path


def _row_col(layout: str, row: dict[str, Any]) -> tuple[tuple, str]:
    if layout == "beta_lambda":
        hp = json.loads(row["hparams"])
        return (row["task"], f"β={hp['beta']:g}"), f"λ={hp['lam']:g}"
    if layout == "task":
        return (row["task"],), row["method"]
    if layout == "reading":
        method, _, reading = row["method"].partition(HEAD_SEP)
        return (row["task"], row["selection"], reading), method
    return (row["task"], row["selection"]), row["method"]


def aggregate(experiment: str, rows: list[dict[str, Any]]) -> dict[tuple, dict[str, Any]]:
    """(row key, column) -> mean, std, seeds of the last-10 return."""
    layout = get_experiment(experiment).layout
    values: dict[tuple, list[float]] = defaultdict(list)
    for r in rows:
        if r["metric"] == "last10_return":
            key, col = _row_col(layout, r)
            values[(key, col)].append(r["value"])
    return {
        k: {"mean": statistics.fmean(v), "std": statistics.pstdev(v), "seeds": len(v)}
        for k, v in values.items()
    }


Figure2Grid = dict[str, dict[tuple[float, float], dict[int, float]]]


def figure2_returns(rows: list[dict[str, Any]]) -> Figure2Grid:
    """Figure 2's grid before any mean: task -> (β, λ) -> seed -> last-10 return."""
    grid: Figure2Grid = defaultdict(lambda: defaultdict(dict))
    for r in rows:
        if r["metric"] == "last10_return":
            hp = json.loads(r["hparams"])
            grid[r["task"]][(hp["beta"], hp["lam"])][r["seed"]] = r["value"]
    return grid


def learning_curves(rows: list[dict[str, Any]]) -> dict[tuple, dict[str, dict[int, list[float]]]]:
    """(task, selection) -> method -> step -> the seeds' evaluation returns."""
    curves: dict[tuple, dict[str, dict[int, list[float]]]] = defaultdict(
        lambda: defaultdict(lambda: defaultdict(list))
    )
    for r in rows:
        if r["metric"] == "return":
            curves[(r["task"], r["selection"])][r["method"]][r["step"]].append(r["value"])
    return curves


def _row_header(layout: str) -> list[str]:
    if layout == "beta_lambda":
        return ["task", "β"]
    return ["task", "data", "reading"] if layout == "reading" else ["task", "data"]


def _fmt(mean: float, std: float | None) -> str:
    return f"{mean:.1f}" if std is None else f"{mean:.1f} ± {std:.1f}"


def _layout(exp: Experiment) -> tuple[list[tuple], list[str], dict[str, bool]]:
    """The table's row keys and columns in the experiment's cell order, and which columns are
    a missing algorithm's."""
    row_keys: list[tuple] = []
    cols: list[str] = []
    missing: dict[str, bool] = {}
    for cell in exp.cells:
        key, col = _row_col(
            exp.layout,
            {
                "task": cell.task,
                "selection": cell.selection,
                "method": cell.method,
                "hparams": json.dumps(dict(cell.hparams)),
            },
        )
        if key not in row_keys:
            row_keys.append(key)
        if col not in cols:
            cols.append(col)
        missing[col] = missing.get(col, False) or cell.missing
    if exp.layout == "reading":  # the readings of one slice together, in the experiment's order
        tasks = list(dict.fromkeys(paper_task(k[0]) for k in row_keys))
        row_keys.sort(key=lambda k: tasks.index(paper_task(k[0])))  # stable: readings in order
    return row_keys, cols, missing


def _header(exp: Experiment, scale: str, prov: dict[str, Any]) -> list[str]:
    """The title, what the numbers are, the commands that made them, the compute and notes."""
    sc = SCALES[scale]
    entries = prov.get("groups", {}).values()
    core_seconds = [g["wall_s"] * g.get("cpu_cores", 1) for g in entries if g.get("wall_s")]
    untimed = len(entries) - len(core_seconds)
    return [
        f"## {exp.title} (paper §{exp.section})",
        "",
        f"Scale **{scale}**: {sc.steps} steps, {sc.seeds} seed(s), {sc.eval_episodes} episodes "
        f"per evaluation; last-10 return, mean ± std over seeds; paper's number below ours. "
        "Made with "
        + (
            ", ".join(f"`{c}`" for c in prov.get("commands", []))
            or f"`poil reproduce {exp.name} --scale {scale}`"
        )
        + layout_note(prov)
        + f"; compute {sum(core_seconds) / 3600:.2f} core-hours (training and evaluation time "
        f"× cores, compilation and pauses left out, summed over {len(core_seconds)} finished "
        "group(s)" + (f"; {untimed} more without timing records" if untimed else "") + ").",
        *(f"Note: {n}" for n in exp.notes),
    ]


def layout_note(prov: dict) -> str:
    """What a reader must have for the same numbers: the store's layout."""
    layout = recorded_layout({"layout": prov.get("layout")}) if prov.get("layout") else None
    if layout is None:
        return ""
    how = "(its default)" if layout == ONE_CORE else f"(`--devices {layout.devices}`)"
    return f"; each group on {layout.describe()}: `poil reproduce` gives these numbers {how}"


def paper_number(key: tuple, col: str, paper: dict) -> tuple[float, float | None] | None:
    """The paper's (mean, std) for our cell (row key, column), None where it has none (a
    row keyed by task alone is Adroit's 5000-demonstration slice)."""
    selection = key[1] if len(key) > 1 else "demos5000"
    return paper.get((paper_task(key[0]), selection, paper_method(col)))


def _table_row(
    key: tuple,
    cols: list[str],
    missing: dict[str, bool],
    agg: dict,
    paper: dict,
    same_run: str | None = None,
) -> tuple[str, list[dict[str, Any]]]:
    """One markdown row (best bold, second underlined, the paper's number below ours) and its
    CSV rows. ``same_run``: what the row's runs are the same as at this scale (its selection
    label says so, and nothing in it is marked best: it is no result of its own)."""
    ours = {c: agg.get((key, c)) for c in cols}
    ranked = [] if same_run else sorted((v["mean"], c) for c, v in ours.items() if v is not None)
    ranked = ranked[::-1]
    best = ranked[0][1] if ranked else None
    second = ranked[1][1] if len(ranked) > 1 else None
    cells, csv_rows = [], []
    for c in cols:
        v = ours[c]
        if missing[c]:
            text = "missing"
        elif v is None:
            text = "not run"
        else:
            text = _fmt(v["mean"], v["std"])
            text = f"**{text}**" if c == best else (f"<u>{text}</u>" if c == second else text)
        if (p := paper_number(key, c, paper)) is not None:
            text += f"<br>paper {_fmt(*p)}"
        cells.append(text)
        csv_rows.append(
            {
                "task": key[0],
                "row": "/".join(str(k) for k in key[1:]),
                "column": c,
                "mean": None if v is None else v["mean"],
                "std": None if v is None else v["std"],
                "seeds": None if v is None else v["seeds"],
                "paper_mean": None if p is None else p[0],
                "paper_std": None if p is None else p[1],
            }
        )
    label = [*map(str, key)]
    if same_run:
        label[1] += f" (the same run as {same_run})"
    return "| " + " | ".join([*label, *cells]) + " |", csv_rows


def render(
    experiment: str, scale: str, results: str | Path = "results", tasks: tuple[str, ...] = ()
) -> tuple[str, str]:
    """(markdown, csv) of the experiment at ``scale`` from ``results/<exp>/<scale>`` (of
    ``tasks`` only, when given). Cells that are one run at this scale (demonstration counts
    above its cap) are marked so, and the aggregates count that run once."""
    exp = get_experiment(experiment)
    out = store_dir(results, experiment, scale)
    path = store_path(results, experiment, scale)
    rows = read_store(path) if path.exists() else []
    rows = [r for r in rows if not tasks or r["task"] in tasks]
    distinct = one_row_per_run(rows, SCALES[scale])
    prov_path = out / "provenance.json"
    prov = json.loads(prov_path.read_text()) if prov_path.exists() else {}
    agg = aggregate(experiment, rows)
    paper = {} if exp.paper_numbers is None else paper_lookup(exp.paper_numbers or experiment)
    row_keys, cols, missing = _layout(exp)
    lines = [
        *_header(exp, scale, prov),
        "",
        "| " + " | ".join([*_row_header(exp.layout)[: len(row_keys[0])], *cols]) + " |",
        "|" + "---|" * (len(row_keys[0]) + len(cols)),
    ]
    table_rows = []
    first_of_run: dict[tuple, tuple] = {}
    for key in row_keys:
        if tasks and key[0] not in tasks:
            continue
        same_run = None
        if exp.layout not in ("task", "beta_lambda"):
            trained = (key[0], SCALES[scale].selection_trained(key[1]), *key[2:])
            first = first_of_run.setdefault(trained, key)
            same_run = None if first == key else f"{first[1]}: {trained[1]} at {scale}"
        line, csv_rows = _table_row(key, cols, missing, agg, paper, same_run)
        lines.append(line)
        table_rows += csv_rows
    if distances := distance_lines(cols, agg, paper):
        lines += ["", *distances]
    if exp.reference and any(r["metric"] == "last10_score" for r in rows):
        lines += ["", *aggregate_lines(exp.reference, distinct)]
    if exp.layout == "reading" and rows:
        lines += ["", *readings_lines(exp, agg, paper, distinct)]
    elif exp.comparisons and any(r["metric"] == "last10_score" for r in rows):
        lines += ["", *comparison_lines(exp.comparisons, distinct)]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(table_rows[0]) if table_rows else ["task"])
    writer.writeheader()
    writer.writerows(table_rows)
    return "\n".join(lines) + "\n", buf.getvalue()


def aggregate_lines(reference: str, rows: list[dict[str, Any]]) -> list[str]:
    return [*_all_methods_lines(reference, rows), "", *pairwise_lines(reference, rows)]


def pairwise_lines(reference: str, rows: list[dict[str, Any]]) -> list[str]:
    pairs = pairwise(rows, reference)
    if not pairs:
        return [f"Pairwise: no method shares a task slice with {reference} yet."]
    lines = [
        f"Pairwise with {reference}, each method over the task slices it shares with "
        f"{reference} (normalised score, IQM [95% CI]):",
        "",
        f"| method | slices | method's IQM | {reference}'s IQM | P({reference} > method) |",
        "|---|---|---|---|---|",
    ]
    for method, e in pairs.items():
        lines.append(
            f"| {method} | {len(e['slices'])} | {format_ci(e['iqm'])} | "
            f"{format_ci(e['reference_iqm'])} | {e['p_reference_better']:.2f} |"
        )
    return lines


def comparison_lines(pairs: tuple[tuple[str, str], ...], rows: list[dict[str, Any]]) -> list[str]:
    lines = [
        "Head to head, each pair over the task slices both have (normalised score, IQM [95% CI]):",
        "",
        "| A | B | slices | A's IQM | B's IQM | P(A > B) |",
        "|---|---|---|---|---|---|",
    ]
    for a, b in pairs:
        e = compare(rows, a, b)
        if e is None:
            lines.append(f"| {a} | {b} | 0 | — | — | — |")
        else:
            lines.append(
                f"| {a} | {b} | {len(e['slices'])} | {format_ci(e['reference_iqm'])} | "
                f"{format_ci(e['iqm'])} | {e['p_reference_better']:.2f} |"
            )
    return lines


def _paper_distance(key: tuple, col: str, v: dict[str, Any], paper: dict) -> float | None:
    """|ours - paper| / |paper| of one cell (mean over seeds), None where the paper has no
    (non-zero) number for it."""
    p = paper_number(key, col, paper)
    if p is None or p[0] == 0:
        return None
    return abs(v["mean"] - p[0]) / abs(p[0])


def distance_lines(cols: list[str], agg: dict[tuple, dict[str, Any]], paper: dict) -> list[str]:
    """Per column: the mean absolute relative distance of our cells from the paper's numbers,
    over the cells that have both (how near a column comes to the paper's levels)."""
    per_col: dict[str, list[float]] = defaultdict(list)
    for (key, col), v in agg.items():
        if (d := _paper_distance(key, col, v, paper)) is not None:
            per_col[col].append(d)
    if not per_col:
        return []
    shown = ", ".join(
        f"{c} {np.mean(per_col[c]):.2f} ({len(per_col[c])})" for c in cols if per_col.get(c)
    )
    every = [d for c in cols for d in per_col.get(c, [])]
    return [
        "Distance to the paper (mean |ours − paper| / |paper| of the last-10 return over the "
        f"cells with a paper number; cells): {shown}; all columns {np.mean(every):.2f} "
        f"({len(every)})."
    ]


COLLAPSE_SCORE = 10.0
"""A normalised score below this is a collapse: the paper's "w/o both" scores 0.1 on door and
5.3 on pen (-52.7 and 253.3), a random policy 0."""


def readings_lines(
    exp: Any,
    agg: dict[tuple, dict[str, Any]],
    paper: dict[tuple[str, str, str], tuple[float, float | None]],
    rows: list[dict[str, Any]],
) -> list[str]:
    """One line per reading: POIL λ=0 against BC on the same reading (IQM [95% CI] of both
    over the slices both have, P(POIL λ=0 > BC)); the mean absolute relative distance of our
    cells from the paper's (every column the paper has a number for); and "w/o both" on door
    and pen (normalised last-10 score, and whether both collapse below ``COLLAPSE_SCORE``)."""
    from poil.envs.tasks import get_task
    from poil.reproduce.experiments import READINGS

    lines = [
        "Readings (normalised score, IQM [95% CI] over seeds and the slices both methods have; "
        "distance: mean |ours - paper| / |paper| over the cells with a paper number; w/o both: "
        f"normalised score on door / pen, collapse below {COLLAPSE_SCORE:g} on both):",
        "",
        "| reading | slices | BC | POIL λ=0 | P(POIL λ=0 > BC) | distance to the paper (cells) "
        "| w/o both door / pen |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in READINGS:
        e = compare(rows, f"POIL λ=0{HEAD_SEP}{r.name}", f"BC{HEAD_SEP}{r.name}")
        if e is None:
            head = "| 0 | — | — | — "
        else:
            head = (
                f"| {len(e['slices'])} | {format_ci(e['iqm'])} | {format_ci(e['reference_iqm'])} | "
                f"{e['p_reference_better']:.2f} "
            )
        distances = [
            d
            for (key, col), v in agg.items()
            if key[2] == r.name and (d := _paper_distance(key, col, v, paper)) is not None
        ]
        distance = f"{np.mean(distances):.2f} ({len(distances)})" if distances else "—"
        collapse = []
        for task in ("door", "pen"):
            v = agg.get(((task, "demos5000", r.name), "POIL w/o both"))
            score = None if v is None else get_task(task).normalized_score(v["mean"])
            collapse.append(None if score is None else float(score))
        if not r.adroit:
            both = "n/a (MuJoCo only)"
        elif None in collapse:
            both = " / ".join("—" if c is None else f"{c:.1f}" for c in collapse)
        else:
            verdict = "collapses" if max(collapse) < COLLAPSE_SCORE else "no collapse"
            both = f"{collapse[0]:.1f} / {collapse[1]:.1f}: {verdict}"
        lines.append(f"| {r.name} {head}| {distance} | {both} |")
    return lines


def _all_methods_lines(reference: str, rows: list[dict[str, Any]]) -> list[str]:
    agg = aggregates(rows, reference)
    if not agg["slices"]:
        return [
            "Across tasks: no task slice has every method's results yet, so no aggregate "
            "(they compare methods on the same slices only)."
        ]
    lines = [
        f"Across tasks (normalised score, {agg['metric']}): IQM with a 95% stratified-bootstrap "
        f"interval over seeds, and the probability that {reference} beats each method, over "
        f"the {len(agg['slices'])} of {agg['all_slices']} task slices that every method has.",
        "",
        f"| method | IQM [95% CI] | P({reference} > method) |",
        "|---|---|---|",
    ]
    for method, e in agg["methods"].items():
        p = e.get("p_reference_better")
        lines.append(
            f"| {method} | {format_ci([e['iqm'], *e['ci95']])} | "
            + ("—" if p is None else f"{p:.2f}")
            + " |"
        )
    return lines


def write_table(experiment: str, scale: str, results: str | Path = "results") -> Path:
    markdown, text = render(experiment, scale, results)
    out = store_dir(results, experiment, scale)
    atomic_write_text(out / "table.md", markdown)
    atomic_write_text(out / "table.csv", text)
    return out / "table.md"
