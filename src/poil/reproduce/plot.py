"""``poil plot``: learning curves per task slice, Figure 2 (return against lambda, one line per
beta, one panel per task) and the aggregate intervals, as PNG and SVG, from the results store."""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np

from poil import plotting
from poil.reproduce.aggregate import aggregates
from poil.reproduce.experiments import SCALES, Cell, Experiment, get_experiment, one_row_per_run
from poil.reproduce.render import figure2_returns, learning_curves
from poil.reproduce.store import read_store, require_store, store_dir

SUFFIXES = (".png", ".svg")


def _natural_key(key: tuple[str, ...]) -> tuple:
    """Sort panels by the numbers in their names as numbers (demos100 < demos500 < demos1000)."""
    return tuple(
        tuple(int(t) if t.isdigit() else t for t in re.split(r"(\d+)", part)) for part in key
    )


def in_cell_order(exp: Experiment, keys: Iterable[Any], of_cell: Callable[[Cell], Any]) -> list:
    """``keys`` (each what ``of_cell`` gives for a cell) in the order of the experiment's cells,
    as ``poil table`` orders its rows; keys no cell gives (a store from older presets) after
    them, numbers sorted as numbers."""
    rank = {k: i for i, k in enumerate(dict.fromkeys(of_cell(c) for c in exp.cells))}
    return sorted(
        keys,
        key=lambda k: (rank.get(k, len(rank)), _natural_key(k if isinstance(k, tuple) else (k,))),
    )


def panel_order(exp: Experiment, keys: Iterable[tuple[str, str]]) -> list[tuple[str, str]]:
    """(task, selection) panels in the order of the experiment's cells."""
    return in_cell_order(exp, keys, lambda c: (c.task, c.selection))


def legend_columns(labels: list[str], width_in: float, fontsize: float = 7.0) -> int:
    """How many legend entries fit side by side in a figure ``width_in`` inches wide: each
    takes its marker (about 0.45 in) and its longest label at about 0.55 em per character."""
    entry = 0.45 + 0.55 * fontsize / 72 * max(len(x) for x in labels)
    return max(1, min(len(labels), 6, int(width_in / entry)))


def _learning_curves(plt, exp: Experiment, rows: list[dict[str, Any]], out: Path) -> list[Path]:
    curves = learning_curves(rows)
    if not curves:
        return []
    panels = panel_order(exp, curves)
    # One colour per method across every panel, and one legend of them all.
    methods = list(dict.fromkeys(m for key in panels for m in curves[key]))
    palette = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    colors = {m: palette[i % len(palette)] for i, m in enumerate(methods)}
    cols = min(3, len(panels))
    nrows = int(np.ceil(len(panels) / cols))
    fig, axes = plt.subplots(nrows, cols, figsize=(4.2 * cols, 3.2 * nrows), squeeze=False)
    for ax, key in zip(axes.ravel(), panels, strict=False):
        for method, by_step in curves[key].items():
            steps = np.array(sorted(by_step))
            values = [np.asarray(by_step[s]) for s in steps]
            mean = [v.mean() for v in values]
            std = [v.std() for v in values]
            plotting.band(
                ax,
                steps,
                mean,
                std,
                label=method,
                alpha=0.15,
                marker_size=2.5,
                color=colors[method],
            )
        ax.set(title=" ".join(key), xlabel="gradient steps", ylabel="return")
        ax.grid(alpha=0.3)
    for ax in axes.ravel()[len(panels) :]:
        ax.set_visible(False)
    handles = [plt.Line2D([], [], color=colors[m], marker="o", ms=3, label=m) for m in methods]
    ncol = legend_columns(methods, fig.get_figwidth())
    fig.legend(handles=handles, loc="lower center", ncol=ncol, fontsize=7)
    fig.suptitle(f"{exp.name}: mean over seeds, band = std, markers = evaluations", fontsize=9)
    legend_rows = int(np.ceil(len(methods) / ncol))
    legend_in = 0.1 + 0.16 * legend_rows  # the legend's height, in inches
    fig.tight_layout(rect=(0, min(0.5, legend_in / fig.get_figheight()), 1, 1))
    return plotting.save(fig, out / "learning_curves", SUFFIXES)


def _figure2(plt, exp: Experiment, rows: list[dict[str, Any]], out: Path) -> list[Path]:
    grid = figure2_returns(rows)
    if not grid:
        return []
    tasks = in_cell_order(exp, grid, lambda c: c.task)
    fig, axes = plt.subplots(1, len(tasks), figsize=(4.2 * len(tasks), 3.3), squeeze=False)
    for ax, task in zip(axes[0], tasks, strict=True):
        for beta in sorted({b for b, _ in grid[task]}):
            lams = sorted(lam for b, lam in grid[task] if b == beta)
            seeds = [list(grid[task][(beta, lam)].values()) for lam in lams]
            mean = np.array([np.mean(v) for v in seeds])
            std = np.array([np.std(v) for v in seeds])
            (line,) = ax.plot(lams, mean, marker="o", label=f"β={beta:g}")
            # the seeds' spread, which decides whether one λ's lead over another means anything
            ax.fill_between(lams, mean - std, mean + std, color=line.get_color(), alpha=0.12)
        ax.set(title=task, xlabel="λ", ylabel="last-10 return (band = std over seeds)")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    return plotting.save(fig, out / "figure2", SUFFIXES)


def _intervals(plt, reference: str, rows: list[dict[str, Any]], out: Path) -> list[Path]:
    if not any(r["metric"] == "last10_score" for r in rows):
        return []
    agg = aggregates(rows, reference)["methods"]
    if not agg:  # no task slice has every method yet
        return []
    methods = list(agg)
    fig, ax = _intervals_axes(plt, len(methods))
    for i, m in enumerate(methods):
        _interval(ax, i, agg[m]["iqm"], *agg[m]["ci95"])
    ax.set_yticks(range(len(methods)), methods)
    fig.tight_layout()
    return plotting.save(fig, out / "aggregates", SUFFIXES)


def _intervals_axes(
    plt, rows: int, of: str = "normalised score", width: float = 6.5, extra: float = 0.0
) -> tuple[Any, Any]:
    fig, ax = plt.subplots(figsize=(width, 0.45 * rows + 1.2 + extra))
    ax.set(xlabel=f"IQM of {of} (95% stratified-bootstrap CI)")
    ax.grid(alpha=0.3, axis="x")
    return fig, ax


def _interval(ax, y: float, point: float, lo: float, hi: float, **style: Any) -> None:
    """One method's IQM (a tick) and 95% interval (a bar) at height ``y``."""
    ax.plot([lo, hi], [y, y], lw=style.pop("lw", 6), alpha=style.pop("alpha", 0.4), **style)
    ax.plot([point], [y], "k|", ms=12)


def comparison_plot(
    entries: list[dict[str, Any]], path: Path, metric: str = "last10_score"
) -> list[Path]:
    """``poil compare``'s entries: per B, its interval and, just above it in grey, A's over the
    same slices, labelled with P(A > B); PNG and SVG at ``path`` (its suffix replaced)."""
    shown = [e for e in entries if e["slices"]]
    if not shown:
        raise ValueError("compare: no method shares a task slice with A, nothing to plot")
    plt = plotting.pyplot()
    of = "normalised score" if metric == "last10_score" else "return"
    fig, ax = _intervals_axes(plt, len(shown), of, width=10, extra=0.3)  # room for labels
    for i, e in enumerate(shown):
        _interval(ax, i, *e["b_iqm"], color=f"C{(0, 1, 2, 3, 4, 5, 6, 8, 9)[i % 9]}")  # no grey
        _interval(ax, i - 0.25, *e["a_iqm"], color="0.5", lw=3)
    labels = [f"{e['b']}  (P(A > B) = {e['p_a_better']:.2f})" for e in shown]
    ax.set_yticks(range(len(shown)), labels, fontsize=8)
    ax.invert_yaxis()  # the order they were named in, top down
    ax.set_title(f"A (grey, over each B's slices): {shown[0]['a']}", fontsize=9)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    return plotting.save(fig, Path(path), SUFFIXES)


def losses_plot(rows: list[Any], path: Path) -> list[Path]:
    """``poil beyond``'s rows (:class:`poil.reproduce.beyond.Row`): one panel per reading, one
    row per loss, its IQM and 95% interval in colour with BC's over the same slices just below
    it in grey, labelled with P(> BC) [95% CI] and its runs in; a loss not compared yet says
    why. The panels share one score axis, so the readings compare by eye. PNG and SVG at
    ``path`` (its suffix replaced)."""
    plt = plotting.pyplot()
    readings = list(dict.fromkeys(r.reading for r in rows))
    losses = list(dict.fromkeys(r.loss for r in rows))
    fig, axes = plt.subplots(
        1, len(readings), figsize=(6.5 * len(readings), 0.5 * len(losses) + 1.4), squeeze=False
    )
    ends = [end for r in rows for interval in (r.iqm, r.bc_iqm) if interval for end in interval[1:]]
    for ax, reading in zip(axes[0], readings, strict=True):
        by_loss = {r.loss: r for r in rows if r.reading == reading}
        for i, loss in enumerate(losses):
            r = by_loss.get(loss)
            if r is None or r.iqm is None:
                why = r.pending if r is not None else "not in this study"
                ax.text(0.02, i, why, transform=ax.get_yaxis_transform(), va="center", fontsize=7)
                continue
            _interval(ax, i, *r.iqm, color=f"C{(0, 1, 2, 3, 4, 5, 6, 8, 9)[i % 9]}")
            label = f"  n {r.runs}/{r.expected}"
            if r.bc_iqm is not None and r.p is not None:
                _interval(ax, i + 0.25, *r.bc_iqm, color="0.5", lw=3)
                label = f"  P {r.p[0]:.2f} [{r.p[1]:.2f}, {r.p[2]:.2f}], n {r.runs}/{r.expected}"
            ax.text(max(r.iqm[2], (r.bc_iqm or r.iqm)[2]), i, label, va="center", fontsize=7)
        if ends:  # room right of the intervals for their labels
            lo, hi = min(ends), max(ends)
            span = max(hi - lo, 1.0)
            ax.set_xlim(lo - 0.05 * span, hi + 0.65 * span)
        else:
            ax.set_xticks([])
        ax.set_yticks(range(len(losses)), losses, fontsize=8)
        ax.set_ylim(len(losses) - 0.4, -0.6)  # the first loss on top
        ax.set(xlabel="IQM of normalised score (95% stratified-bootstrap CI)")
        ax.set_title(f"{reading}: P = P(> BC); grey: BC over the same slices", fontsize=9)
        ax.grid(alpha=0.3, axis="x")
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    return plotting.save(fig, Path(path), SUFFIXES)


def write_plots(
    experiment: str, scale: str, results: str | Path = "results", tasks: tuple[str, ...] = ()
) -> list[Path]:
    """The store's plots beside it; of ``tasks`` only, in an ``only-<tasks>`` folder there."""
    plt = plotting.pyplot()
    exp = get_experiment(experiment)
    out = store_dir(results, experiment, scale)
    rows = one_row_per_run(read_store(require_store(results, experiment, scale)), SCALES[scale])
    if tasks:
        rows = [r for r in rows if r["task"] in tasks]
        out = out / f"only-{'-'.join(tasks)}"
        out.mkdir(exist_ok=True)
    paths = _learning_curves(plt, exp, rows, out)
    if exp.layout == "beta_lambda":
        paths += _figure2(plt, exp, rows, out)
    if exp.reference:
        paths += _intervals(plt, exp.reference, rows, out)
    return paths
