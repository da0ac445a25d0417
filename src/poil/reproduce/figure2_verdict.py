"""Figure 2's four statements (§4.3.2) read from its grid of (β, λ) cells: λ = 0 the best λ at
each β, the return falling with λ (Page's trend test) and λ = 3 below λ = 0, β = 0.2 the best β
at each λ, and (β = 0.2, λ = 0) the best cell; the verdict by the criteria docs/REPORT.md fixes
("Figure 2 under H1ε"), and how often each statement survives resampling the seeds.

Pure functions of a task's cell means ``(β, λ) -> return`` or of a store's rows;
``poil.reproduce.claims`` prints them per store.
"""

from __future__ import annotations

import itertools
import statistics
from collections import Counter, defaultdict

from scipy.stats import page_trend_test, spearmanr  # jax's own dependency

from poil.reproduce.render import figure2_returns

CellMeans = dict[tuple[float, float], float]
"""One task's grid: (β, λ) -> the seed-mean last-10 return."""

FIGURE2_CELLS = 5 * 7  # β × λ per task, as §4.3.2 lists them
FIGURE2_TASKS = 3
# how many of the three tasks each statement must hold on
FIGURE2_NEEDED = {1: FIGURE2_TASKS, 2: FIGURE2_TASKS, 3: 2, 4: FIGURE2_TASKS}


def cell_means(
    cells: dict[tuple[float, float], dict[int, float]], seeds: tuple[int, ...] | None = None
) -> CellMeans:
    """Each (β, λ) cell's mean over its seeds, or over ``seeds`` (a draw, repeats allowed):
    the tables' seed-mean (fsum, so the seeds' order does not change it)."""
    return {
        cell: statistics.fmean(by_seed.values() if seeds is None else [by_seed[s] for s in seeds])
        for cell, by_seed in cells.items()
    }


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
            held.update(_statements_held(cell_means(cells, draw)))
        counts = ", ".join(f"({k}) {held[k]}" for k in FIGURE2_NEEDED)
        lines.append(f"{task} statements held over {len(draws)} seed resamplings: {counts}")
    return lines


def _lam0_best(mean: CellMeans) -> int:
    """At how many β λ = 0 is the best λ."""
    betas = {b for b, _ in mean}
    return sum(
        max((lam for bb, lam in mean if bb == b), key=lambda lam: mean[(b, lam)]) == 0.0
        for b in betas
    )


def _beta02_best(mean: CellMeans) -> int:
    """At how many λ β = 0.2 is the best β."""
    lams = {lam for _, lam in mean}
    return sum(
        max((b for b, ll in mean if ll == lam), key=lambda b: mean[(b, lam)]) == 0.2 for lam in lams
    )


def _lam3_worse(mean: CellMeans) -> list[bool]:
    betas = sorted({b for b, _ in mean})
    return [mean[(b, 3.0)] < mean[(b, 0.0)] for b in betas if {(b, 0.0), (b, 3.0)} <= set(mean)]


def _statements_held(mean: CellMeans) -> set[int]:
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


def figure2_verdict(means: dict[str, CellMeans]) -> str:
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


def task_summary(mean: CellMeans) -> str:
    """One task's grid in one line: each statement's count, λ's rank correlation with the
    return, both trend tests, the rank of (β = 0.2, λ = 0) and the ``ratio_pairs`` spreads."""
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
            f"Page's test of return falling with λ p = {lam_trend[0]:.2g} ({lam_trend[1]} β)"
        )
    parts.append(f"β=0.2 best at {beta02_best} of {len(lams)} λ")
    beta_trend = falling_trend_p({(lam, b): v for (b, lam), v in mean.items()})
    if beta_trend is not None:
        parts.append(f"of return falling with β p = {beta_trend[0]:.2g} ({beta_trend[1]} λ)")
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


def falling_trend_p(mean: CellMeans) -> tuple[float, int] | None:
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


def ratio_pairs(mean: CellMeans) -> tuple[list[float], list[float]]:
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
