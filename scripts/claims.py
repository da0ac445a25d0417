"""The paper's claims against the results stores: for each, the comparison that decides it.

    python scripts/claims.py [--results results]

Each claim prints `poil compare`'s table (IQM [95% CI] of A and B over the slices both have,
P(A > B)), or its own summary (Table 3's "w/o both" per task, Table 4's rows where POIL leads,
Figure 2's best λ per β, λ's rank correlation with the return and best β per λ, its verdict
by the REPORT's criteria and how often each statement survives resampling the seeds, the
seeds' spread and the training cost per method); a claim whose store is missing or shares no
slice yet says "pending", and a Figure 2 still running says what its complete tasks decide.
The chosen reading is ``CHOSEN_READING``; R0 (the Gaussian head) is printed beside it where
the stores have it.
"""

from __future__ import annotations

import argparse
import itertools
import statistics
from collections import Counter, defaultdict
from pathlib import Path

from scipy.stats import page_trend_test, spearmanr  # jax's own dependency

from poil.reproduce.compare_stores import compare_lines, compare_stores
from poil.reproduce.experiments import CHOSEN_READING as R
from poil.reproduce.experiments import STOPPED_NEGATIVE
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
        means = {task: _cell_means(cells) for task, cells in grid.items()}
        if not means:
            lines.append(f"{experiment}:{scale}: pending: no run of it yet")
            continue
        cells = [f"{task} {_figure2_cell(by_cell)}" for task, by_cell in sorted(means.items())]
        lines.append(f"{experiment}:{scale}: " + "; ".join(cells))
        lines.append(f"{experiment}:{scale}: {figure2_verdict(means)}")
        lines += [f"{experiment}:{scale}: {line}" for line in lam_seed_lines(rows)]
        lines += [f"{experiment}:{scale}: {line}" for line in seed_resampling_lines(rows)]
    return lines


def lam_seed_lines(rows: list[dict]) -> list[str]:
    """Per task, each λ's seeds over every β, then each seed's cells at λ > 0: their median
    and their lowest last-10 return. A column's mean can fall with λ through a few failing
    seeds while its typical seed does not, and the failures can be one seed's."""
    by_lam: dict[str, dict[float, list[float]]] = defaultdict(lambda: defaultdict(list))
    by_seed: dict[str, dict[int, list[float]]] = defaultdict(lambda: defaultdict(list))
    for task, cells in figure2_returns(rows).items():
        for (_, lam), by_member_seed in cells.items():
            by_lam[task][lam] += by_member_seed.values()
            if lam > 0:
                for seed, value in by_member_seed.items():
                    by_seed[task][seed].append(value)

    def spread(groups: dict, name: str) -> str:
        return ", ".join(
            f"{name}={k:g} {statistics.median(v):.0f} / {min(v):.0f}"
            for k, v in sorted(groups.items())
        )

    return [
        line
        for task in sorted(by_lam)
        for line in (
            f"{task} seeds per λ (median / lowest): {spread(by_lam[task], 'λ')}",
            f"{task} λ > 0 per seed (median / lowest): {spread(by_seed[task], 'seed')}",
        )
    ]


def seed_resampling_lines(rows: list[dict]) -> list[str]:
    """Per complete task, how often each statement holds when the seeds are drawn again: every
    ordered draw of n of its n seeds with replacement (27 for 3), one draw for the whole grid,
    since a seed's members share their key's stream (initialisation, negatives, minibatches)
    in every cell. With 3 seeds this is coarse; it says which verdicts rest on one seed."""
    lines = []
    for task, cells in sorted(figure2_returns(rows).items()):
        seeds = sorted({seed for by_seed in cells.values() for seed in by_seed})
        if len(cells) < FIGURE2_CELLS or any(sorted(v) != seeds for v in cells.values()):
            continue
        draws = list(itertools.product(seeds, repeat=len(seeds)))
        held: Counter[int] = Counter()
        for draw in draws:
            held.update(_statements_held(_cell_means(cells, draw)))
        counts = ", ".join(f"({k}) {held[k]}" for k in FIGURE2_NEEDED)
        lines.append(f"{task} statements held over {len(draws)} seed resamplings: {counts}")
    return lines


def _cell_means(
    cells: dict[tuple[float, float], dict[int, float]], seeds: tuple[int, ...] | None = None
) -> dict[tuple[float, float], float]:
    """Each (β, λ) cell's mean over its seeds, or over ``seeds`` (a draw, repeats allowed):
    the tables' seed-mean (fsum, so the seeds' order does not change it)."""
    return {
        cell: statistics.fmean(by_seed.values() if seeds is None else [by_seed[s] for s in seeds])
        for cell, by_seed in cells.items()
    }


def _lam0_best(mean: dict[tuple[float, float], float]) -> int:
    """At how many β λ = 0 is the best λ."""
    betas = {b for b, _ in mean}
    return sum(
        max((lam for bb, lam in mean if bb == b), key=lambda lam: mean[(b, lam)]) == 0.0
        for b in betas
    )


def _beta02_best(mean: dict[tuple[float, float], float]) -> int:
    """At how many λ β = 0.2 is the best β."""
    lams = {lam for _, lam in mean}
    return sum(
        max((b for b, ll in mean if ll == lam), key=lambda b: mean[(b, lam)]) == 0.2 for lam in lams
    )


def _lam3_worse(mean: dict[tuple[float, float], float]) -> list[bool]:
    betas = sorted({b for b, _ in mean})
    return [mean[(b, 3.0)] < mean[(b, 0.0)] for b in betas if {(b, 0.0), (b, 3.0)} <= set(mean)]


FIGURE2_CELLS = 5 * 7  # β × λ per task, as §4.3.2 lists them
FIGURE2_TASKS = 3
# how many of the three tasks each statement must hold on
FIGURE2_NEEDED = {1: FIGURE2_TASKS, 2: FIGURE2_TASKS, 3: 2, 4: FIGURE2_TASKS}


def _statements_held(mean: dict[tuple[float, float], float]) -> set[int]:
    """Which of the four statements hold on one task's complete grid."""
    held = set()
    if _lam0_best(mean) >= 3:
        held.add(1)
    trend = falling_trend_p(mean)
    if trend is not None and trend[0] < 0.05 and sum(_lam3_worse(mean)) >= 3:
        held.add(2)
    if _beta02_best(mean) >= 4:
        held.add(3)
    if max(mean, key=mean.__getitem__) == (0.2, 0.0):
        held.add(4)
    return held


def _verdict_word(holding: int) -> str:
    return "reproduced" if holding == 4 else "partly" if holding else "not reproduced"


def _numbered(ks: list[int], one: str, many: str) -> str:
    """'statement 2 holds', 'statements 1, 3 hold': ``one`` and ``many`` are the verb's forms."""
    if len(ks) == 1:
        return f"statement {ks[0]} {one}"
    return f"statements {', '.join(map(str, ks))} {many}"


def figure2_verdict(means: dict[str, dict[tuple[float, float], float]]) -> str:
    """The verdict on §4.3.2's four statements by the criteria docs/REPORT.md fixes ("Figure 2
    under H1ε"), once all three tasks' grids are complete: (1) λ = 0 the best λ at >= 3 of 5 β
    and (2) Page's test of the return falling with λ p < 0.05 with λ = 3 below λ = 0 at >= 3
    of 5 β, each on every task; (3) β = 0.2 the best β at >= 4 of 7 λ on >= 2 of 3 tasks;
    (4) (β = 0.2, λ = 0) the best cell on every task. Before then, what the complete tasks
    already decide: a statement fails once more tasks fail it than it may spare."""
    cells = sum(len(m) for m in means.values())
    complete = {t: m for t, m in sorted(means.items()) if len(m) >= FIGURE2_CELLS}
    held = {t: _statements_held(m) for t, m in complete.items()}
    per_task = {k: [t for t in held if k in held[t]] for k in FIGURE2_NEEDED}
    holds = [k for k, n in FIGURE2_NEEDED.items() if len(per_task[k]) >= n]
    fails = [
        k for k, n in FIGURE2_NEEDED.items() if len(complete) - len(per_task[k]) > FIGURE2_TASKS - n
    ]
    if len(complete) < FIGURE2_TASKS:
        pending = f"verdict pending ({cells} of {FIGURE2_TASKS * FIGURE2_CELLS} cells)"
        if not complete:
            return pending
        open_ = [k for k in FIGURE2_NEEDED if k not in holds and k not in fails]
        decided = [
            _numbered(ks, one, many)
            for ks, one, many in (
                (holds, "holds", "hold"),
                (fails, "fails", "fail"),
                (open_, "open", "open"),
            )
            if ks
        ]
        outcomes = dict.fromkeys(
            _verdict_word(n) for n in range(len(holds), len(FIGURE2_NEEDED) - len(fails) + 1)
        )
        return (
            f"{pending}; on the complete {', '.join(complete)}: {', '.join(decided)}; "
            f"so {' or '.join(outcomes)}"
        )
    told = ", ".join(f"({k}) {', '.join(per_task[k]) or 'no task'}" for k in per_task)
    held_line = _numbered(holds, "holds", "hold") if holds else "no statement holds"
    return f"verdict {_verdict_word(len(holds))}: {held_line}; each holds on {told}"


def _figure2_cell(mean: dict[tuple[float, float], float]) -> str:
    betas, lams = sorted({b for b, _ in mean}), sorted({lam for _, lam in mean})
    lam0_best, lam3_worse, beta02_best = _lam0_best(mean), _lam3_worse(mean), _beta02_best(mean)
    # "smaller values of λ lead to higher performance": the rank correlation of λ and the
    # return along each β's row, which a single noisy best cell does not decide
    rhos = [
        spearmanr(
            [lam for bb, lam in mean if bb == b], [v for (bb, _), v in mean.items() if bb == b]
        ).statistic
        for b in betas
        if sum(bb == b for bb, _ in mean) > 1
    ]
    parts = [f"λ=0 best at {lam0_best} of {len(betas)} β"]
    if lam3_worse:
        parts.append(f"λ=3 below λ=0 at {sum(lam3_worse)} of {len(lam3_worse)} β")
    if rhos:
        parts.append(f"ρ(λ, return) median {statistics.median(rhos):+.2f} over {len(rhos)} β")
    lam_trend = falling_trend_p(mean)
    if lam_trend is not None:
        parts.append(
            f"Page's test of return falling with λ p = {lam_trend[0]:.3g} ({lam_trend[1]} β)"
        )
    parts.append(f"β=0.2 best at {beta02_best} of {len(lams)} λ")
    beta_trend = falling_trend_p({(lam, b): v for (b, lam), v in mean.items()})
    if beta_trend is not None:
        parts.append(f"of return falling with β p = {beta_trend[0]:.3g} ({beta_trend[1]} λ)")
    if (0.2, 0.0) in mean:
        rank = 1 + sum(v > mean[(0.2, 0.0)] for v in mean.values())
        parts.append(f"(β=0.2, λ=0) ranks {rank} of {len(mean)}")
    ratio, lam = ratio_pairs(mean)
    if ratio and lam:
        parts.append(
            f"cells of equal λ/β differ by {statistics.fmean(ratio):.0f} ({len(ratio)} "
            f"pairs), of equal λ by {statistics.fmean(lam):.0f} ({len(lam)})"
        )
    return ", ".join(parts)


def falling_trend_p(mean: dict[tuple[float, float], float]) -> tuple[float, int] | None:
    """Page's L test that the return falls as the second key rises, each first key a block
    (only blocks with every column): its p-value and the number of blocks; None with fewer
    than 2 blocks or 3 columns. "Smaller λ is better at most β" read as one ordered test over
    the grid, which neither a single best cell nor one row's ρ decides."""
    columns = sorted({c for _, c in mean}, reverse=True)  # predicted: return rising along it
    blocks = [
        [mean[(r, c)] for c in columns]
        for r in sorted({r for r, _ in mean})
        if all((r, c) in mean for c in columns)
    ]
    if len(blocks) < 2 or len(columns) < 3:
        return None
    return float(page_trend_test(blocks).pvalue), len(blocks)


def ratio_pairs(mean: dict[tuple[float, float], float]) -> tuple[list[float], list[float]]:
    """The return differences of the pairs of cells (λ > 0) with equal λ/β, and of those with
    equal λ and another β. Under Adam, which undoes a constant scale of the gradient, the update
    β σ(−β m) ∇(−m) + λ ∇(−log π(a_E|s)) depends on λ/β and, through the weights σ(−β m), on
    β: where those weights vary little, equal λ/β trains alike and β alone matters less."""
    cells = [(b, lam, v) for (b, lam), v in mean.items() if lam > 0]
    ratio, same_lam = [], []
    for i, (b1, l1, v1) in enumerate(cells):
        for b2, l2, v2 in cells[i + 1 :]:
            if abs(l1 / b1 - l2 / b2) < 1e-9:
                ratio.append(abs(v1 - v2))
            elif l1 == l2:
                same_lam.append(abs(v1 - v2))
    return ratio, same_lam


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


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--results", type=Path, default=Path("results"))
    p.add_argument(
        "--work",
        type=Path,
        default=Path("runs/reproduce"),
        help="run directories of groups finished but not yet stored",
    )
    args = p.parse_args()
    results = args.results
    lines = [f"Chosen reading: {R}.", ""]
    for title, a, b in COMPARISONS:
        lines += [*comparison(title, a, b, results), ""]
    lines += [*collapse_lines(results), "", *table4_lines(results), ""]
    lines += [*figure2_lines(results), ""]
    lines += [*stability_lines(results), "", *cost_lines(results, args.work)]
    print("\n".join(lines))


if __name__ == "__main__":
    main()
