"""The paper's claims against the results stores: for each, the comparison that decides it
(``poil claims``; docs/REPORT.md's at-a-glance block quotes it).

Each claim prints `poil compare`'s table (IQM [95% CI] of A and B over the slices both have,
P(A > B)), or its own summary (Table 3's "w/o both" per task, Table 4's rows where POIL leads,
Figure 2's best λ per β, λ's rank correlation with the return and best β per λ, its verdict
by the REPORT's criteria and how often each statement survives resampling the seeds
(``poil.reproduce.figure2_verdict``), the seeds' spread and the training cost per method); a
claim whose store is missing or shares no slice yet says "pending", and a Figure 2 still
running says what its complete tasks decide. The chosen reading is ``CHOSEN_READING``; R0 (the
Gaussian head) is printed beside it where the stores have it.
"""

from __future__ import annotations

import statistics
from collections import defaultdict
from pathlib import Path

from poil.reproduce.compare_stores import compare_lines, compare_stores
from poil.reproduce.experiments import CHOSEN_READING as R
from poil.reproduce.experiments import STOPPED_NEGATIVE
from poil.reproduce.figure2_verdict import (
    cell_means,
    figure2_verdict,
    lam_seed_lines,
    seed_resampling_lines,
    task_summary,
)
from poil.reproduce.render import COLLAPSE_SCORE, aggregate, figure2_returns
from poil.reproduce.status import experiment_status, member_step_rates
from poil.reproduce.store import read_store, store_path

COMPARISONS = (
    (
        "Table 1 (§4.1), chosen reading: POIL λ=0 against BC on the same head",
        f"table1_reading:full:POIL λ=0 · {R}",
        [f"table1_reading:full:BC · {R}"],
    ),
    (
        "Table 1 (§4.1), chosen reading: POIL λ=0 against the baselines (Gaussian head)",
        f"table1_reading:full:POIL λ=0 · {R}",
        ["table1:full"],
    ),
    ("Table 1 (§4.1), R0: POIL λ=0 against BC", "table1:full:POIL λ=0", ["table1:full:BC"]),
    # H1 (the ε = 1e-6 clamp) is the reading that gives the paper's Table 1 pattern.
    (
        "Table 1 (§4.1), H1: POIL λ=0 against BC on the same head",
        "table1_reading_h1:full:POIL λ=0 · H1",
        ["table1_reading_h1:full:BC · H1"],
    ),
    # Why POIL beats BC under H1: its weighting of the pairs (the stopped negative keeps only
    # that) or its negative (table1_mechanism).
    (
        "Table 1 under H1: POIL λ=0 with its negative stopped against POIL λ=0 and BC",
        f"table1_mechanism:full:{STOPPED_NEGATIVE} · H1",
        ["table1_mechanism:full:POIL λ=0 · H1", "table1_mechanism:full:BC · H1"],
    ),
    (
        "Table 2 (§4.2), chosen reading: POIL against the baselines on Adroit",
        f"table3_reading:full:POIL · {R}",
        ["table2:full"],
    ),
    ("Table 2 (§4.2), R0: POIL λ=0 against the baselines", "table2:full:POIL λ=0", ["table2:full"]),
    (
        "Table 3 (§4.3.1), chosen reading: POIL against BC and its ablations",
        f"table3_reading:full:POIL · {R}",
        ["table3_reading:full"],
    ),
    # Swamy et al. (2025, Theorem 2.4): linear POIL ("w/o sigmoid") converges to BC's gradient.
    (
        "§4.3.1 and Swamy et al., chosen reading: linear POIL (w/o sigmoid) against BC",
        f"table3_reading:full:POIL w/o sigmoid · {R}",
        [f"table3_reading:full:BC · {R}"],
    ),
    (
        "§4.3.1 and Swamy et al., R0: linear POIL (w/o sigmoid) against BC",
        "table3:full:POIL w/o sigmoid · gauss",
        ["table3:full:BC · gauss"],
    ),
    (
        "Table 4 (§4.3.3), chosen reading: POIL against MCNN+MLP over every number of "
        "demonstrations",
        f"table4_reading:full:POIL · {R}",
        ["table4_reading:full:MCNN+MLP"],
    ),
)


def comparison(title: str, a: str, b: list[str], results: Path) -> list[str]:
    try:
        entries = compare_stores(a, b, results)
    except (FileNotFoundError, ValueError) as e:
        return [f"### {title}", "", f"pending: {e}"]
    if not any(e["slices"] for e in entries):
        return [f"### {title}", "", "pending: no slice in common yet"]
    return [f"### {title}", "", *compare_lines(entries)]


def _rows(results: Path, experiment: str, scale: str = "full") -> list[dict] | None:
    path = store_path(results, experiment, scale)
    return read_store(path) if path.is_file() else None


def collapse_lines(results: Path) -> list[str]:
    """Table 3's "w/o both" under the chosen reading: its normalised score per task."""
    title = (
        f'### Table 3 (§4.3.1), chosen reading: "w/o both" collapses (score < {COLLAPSE_SCORE:g})'
    )
    rows = _rows(results, "table3_reading")
    method = f"POIL w/o both · {R}"
    scores: dict[str, list[float]] = defaultdict(list)
    for r in rows or []:
        if r["method"] == method and r["metric"] == "last10_score":
            scores[r["task"]].append(r["value"])
    if not scores:
        return [title, "", "pending: no run of it yet"]
    cells = [f"{t} {statistics.fmean(v):.1f}" for t, v in sorted(scores.items())]
    collapsed = sum(statistics.fmean(v) < COLLAPSE_SCORE for v in scores.values())
    return [title, "", f"{', '.join(cells)}: collapses on {collapsed} of {len(scores)} tasks"]


TABLE4_STORES = (
    ("table4_reading", "full", f"POIL · {R}", ("MCNN+MLP", f"BC · {R}")),
    ("table4", "reduced", "POIL", ("MCNN+MLP",)),  # R0
)


def table4_lines(results: Path) -> list[str]:
    """Table 4's "at every number of demonstrations" (§4.3.3): per task, the rows (numbers of
    demonstrations) where POIL's seed-mean last-10 return is above each other method's."""
    lines = ["### Table 4 (§4.3.3): POIL above MCNN+MLP at each number of demonstrations", ""]
    for experiment, scale, poil, others in TABLE4_STORES:
        # the tables' seed-mean of each (task, demonstrations) row and method
        mean = {
            k: c["mean"]
            for k, c in aggregate(experiment, _rows(results, experiment, scale) or []).items()
        }
        if not mean:
            lines.append(f"{experiment}:{scale}: pending: no run of it yet")
            continue
        cells = []
        for other in others:
            for task in sorted({key[0] for key, _ in mean}):
                rows = [
                    (mean[(key, poil)], mean[(key, other)])
                    for key, m in mean
                    if m == poil and key[0] == task and (key, other) in mean
                ]
                above = sum(a > b for a, b in rows)
                cells.append(
                    f"{task} above {other} at {above} of {len(rows)}"
                    if rows
                    else f"{task} against {other} pending"
                )
        lines.append(f"{experiment}:{scale}: {poil}: " + "; ".join(cells))
    return lines


FIGURE2_STORES = (("fig2_reading", "full"), ("fig2", "reduced"))  # the chosen reading; R0


def figure2_lines(results: Path) -> list[str]:
    """Figure 2's four statements (§4.3.2), per task, from each seed-mean last-10 return:
    λ = 0 the best λ at a β, λ = 3 below λ = 0, β = 0.2 the best β at a λ, and the rank of
    (β = 0.2, λ = 0) among the grid's cells."""
    lines = ["### Figure 2 (§4.3.2): λ = 0 best at each β, λ = 3 worse, β = 0.2 best at each λ", ""]
    for experiment, scale in FIGURE2_STORES:
        rows = _rows(results, experiment, scale) or []
        grid = figure2_returns(rows)
        means = {task: cell_means(cells) for task, cells in grid.items()}
        if not means:
            lines.append(f"{experiment}:{scale}: pending: no run of it yet")
            continue
        cells = [f"{task} {task_summary(by_cell)}" for task, by_cell in sorted(means.items())]
        lines.append(f"{experiment}:{scale}: " + "; ".join(cells))
        lines.append(f"{experiment}:{scale}: {figure2_verdict(means)}")
        lines += [f"{experiment}:{scale}: {line}" for line in lam_seed_lines(rows)]
        lines += [f"{experiment}:{scale}: {line}" for line in seed_resampling_lines(rows)]
    return lines


STABILITY_STORES = ("table1", "table1_reading")


def stability_lines(results: Path) -> list[str]:
    """'Enhances ... stability' (abstract): each method's spread over seeds, the seeds'
    population std of the last-10 return over its mean's magnitude, median over the slices
    (Table 1 at full scale, under R0 and under the chosen reading)."""
    lines = [
        "### Stability (abstract): seeds' std / |mean| of the last-10 return, median over slices",
        "",
    ]
    for experiment in STABILITY_STORES:
        spread: dict[str, list[float]] = defaultdict(list)
        for (_, method), cell in aggregate(experiment, _rows(results, experiment) or []).items():
            if cell["seeds"] > 1 and cell["mean"]:  # the tables' mean ± std of each cell
                spread[method].append(cell["std"] / abs(cell["mean"]))
        if not spread:
            lines.append(f"{experiment}:full: pending")
            continue
        order = sorted(spread.items(), key=lambda kv: statistics.median(kv[1]))
        cells = [f"{m} {statistics.median(c):.3f} ({len(c)} slices)" for m, c in order]
        lines.append(f"{experiment}:full: " + "; ".join(cells))
    return lines


COST_STORES = ("table1", "table3")
"""Where the cost per method is measured: Table 1's six methods (POIL's lambdas as one program
of six members, the others three) and Table 3's BC beside POIL at three members each."""


def cost_lines(results: Path, work: Path) -> list[str]:
    """'Enhances computational efficiency' (§1): core-milliseconds per member-step of each
    algorithm over a store's finished groups (training and evaluation, compilation left out;
    the rate ``poil status`` estimates with), and the ratio to BC's."""
    lines = ["### Computational cost (§1): core-ms per member-step, training and evaluation", ""]
    for experiment in COST_STORES:
        statuses = [
            s
            for s in experiment_status(experiment, "full", work, results)
            if s.state == "done" and s.core_s
        ]
        rates = {k[0]: v for k, v in member_step_rates(statuses).items() if k[1:] == ("",)}
        if not rates:
            lines.append(f"{experiment}:full: pending (no finished group with its time)")
            continue
        widths: dict[str, set[int]] = defaultdict(set)
        for s in statuses:
            widths[s.algo].add(s.members)
        width = {a: "/".join(map(str, sorted(w))) for a, w in widths.items()}
        bc = rates.get("bc")
        cells = [
            f"{algo} {rate * 1e3:.2f} ({width[algo]} members"
            + (f", {rate / bc:.2f}× BC)" if bc else ")")
            for algo, rate in sorted(rates.items(), key=lambda kv: kv[1])
        ]
        lines.append(f"{experiment}:full, {len(statuses)} groups: " + "; ".join(cells))
    return lines


def claims_lines(results: Path, work: Path) -> list[str]:
    """Every claim's lines, in docs/REPORT.md's order; ``work``: the run directories of groups
    finished but not yet stored (for the training cost)."""
    lines = [f"Chosen reading: {R}.", ""]
    for title, a, b in COMPARISONS:
        lines += [*comparison(title, a, b, results), ""]
    lines += [*collapse_lines(results), "", *table4_lines(results), ""]
    lines += [*figure2_lines(results), ""]
    lines += [*stability_lines(results), "", *cost_lines(results, work)]
    return lines
