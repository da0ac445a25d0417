"""Your own runs compared and plotted: the statistics the paper's tables use
(:mod:`poil.reproduce.aggregate`: IQM with stratified-bootstrap intervals, the probability of
improvement) over the runs' per-seed headline numbers, and their learning curves.

Runs come as a run (or its path), a list of them, or ``{label: run or [runs]}``: a label is one
method, and its runs on several tasks or demonstrations are its task slices (each run's seeds the
samples of its slice). A slice is a task and the demonstrations' content (their digest): two
runs are compared only where they were trained on the same data. Unlabelled runs are named by
their directory; a run that trains several hyper-parameter settings gives one method per
setting.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from poil.api.run import Run
from poil.reproduce.aggregate import LEVEL, stratified_bootstrap_ci
from poil.reproduce.aggregate import compare as compare_rows
from poil.validation import ConfigError

if TYPE_CHECKING:
    import pandas as pd

Runs = Run | str | Path | Iterable[Run | str | Path] | Mapping[str, Any]
Metric = Literal["score", "return"]


def _as_run(run: Run | str | Path) -> Run:
    return run if isinstance(run, Run) else Run(run)


def labelled(runs: Runs) -> list[tuple[str | None, Run]]:
    """(label or None, run) for each run given."""
    if isinstance(runs, Run | str | Path):
        return [(None, _as_run(runs))]
    if isinstance(runs, Mapping):
        out = []
        for label, some in runs.items():
            some = [some] if isinstance(some, Run | str | Path) else list(some)
            out += [(str(label), _as_run(r)) for r in some]
        return out
    return [(None, _as_run(r)) for r in runs]


def seed_rows(runs: Runs, metric: Metric = "score") -> list[dict[str, Any]]:
    """One row per member of every run: method, task, selection, seed and value (the
    member's headline ``last_k_score`` or ``last_k_return``), in the form
    :mod:`poil.reproduce.aggregate` reads (``metric`` the headline's key)."""
    key = f"last_k_{metric}"
    rows = []
    for label, run in labelled(runs):
        cfg = run.config
        for m in run.summary["members"]:
            value = m.get(key)
            if value is None:
                raise ConfigError(
                    f"{run.path}: task {cfg.task} has no reference scores to normalise by: "
                    "compare returns instead (metric='return', poil compare --metric "
                    "last10_return)"
                )
            rows.append(
                {
                    "metric": key,
                    "method": run.label(m["hparams"], label),
                    "task": cfg.task,
                    "selection": run.data["sha256"],
                    "seed": m["seed"],
                    "value": float(value),
                }
            )
    return rows


def compare(
    runs: Runs,
    baseline: str | Run | Path | None = None,
    *,
    metric: Metric = "score",
    level: float = LEVEL,
) -> pd.DataFrame:
    """Each method against ``baseline`` (a label, or a run: its label; default: the first
    method), over the task slices both have: the method's IQM with its stratified-bootstrap
    interval at ``level``, P(method > baseline) with its interval, and the slices compared
    (the code poil's claims use). The baseline's own row has its IQM over all its slices."""
    import pandas as pd

    rows = seed_rows(runs, metric)
    methods = list(dict.fromkeys(r["method"] for r in rows))
    if isinstance(baseline, Run | Path) or (
        isinstance(baseline, str) and baseline not in methods and Path(baseline).is_dir()
    ):
        baseline = _as_run(baseline).label()
    base = baseline if baseline is not None else methods[0]
    if base not in methods:
        raise ConfigError(f"baseline={base!r}: expected one of the methods: {', '.join(methods)}")
    out = []
    for method in methods:
        if method == base:
            own = [np.asarray(v) for v in _per_slice(rows, method).values()]
            point, lo, hi = stratified_bootstrap_ci(own, level=level)
            entry = {"p_better": np.nan, "p_low": np.nan, "p_high": np.nan}
            slices = len(own)
        else:
            c = compare_rows(rows, method, base, metric=f"last_k_{metric}", level=level)
            if c is None:
                out.append({"method": method, "slices": 0})
                continue
            point, lo, hi = c["reference_iqm"]
            p, p_lo, p_hi = c["p_reference_better_ci"]
            entry = {"p_better": p, "p_low": p_lo, "p_high": p_hi}
            slices = len(c["slices"])
        out.append(
            {
                "method": method,
                "slices": slices,
                "iqm": point,
                "iqm_low": lo,
                "iqm_high": hi,
                **entry,
            }
        )
    table = pd.DataFrame(
        out,
        columns=["method", "slices", "iqm", "iqm_low", "iqm_high", "p_better", "p_low", "p_high"],
    )
    table.attrs.update({"baseline": base, "metric": metric, "level": level})
    return table


def _per_slice(rows: list[dict[str, Any]], method: str) -> dict[tuple, list[float]]:
    by: dict[tuple, list[float]] = {}
    for r in rows:
        if r["method"] == method:
            by.setdefault((r["task"], r["selection"]), []).append(r["value"])
    return by


def comparison_lines(table: pd.DataFrame) -> list[str]:
    """``compare``'s table as markdown, the baseline and the metric said above it."""
    a = table.attrs
    pct = f"{a['level']:.0%}"
    lines = [
        f"Each method against {a['baseline']} ({a['metric']}, per-seed headline): IQM "
        f"[{pct} stratified-bootstrap CI] and P(method > {a['baseline']}) [{pct} CI], over "
        "the task slices both have.",
        "",
        f"| method | slices | IQM [{pct} CI] | P(> {a['baseline']}) [{pct} CI] |",
        "|---|---|---|---|",
    ]
    for r in table.itertuples():
        if not r.slices:
            lines.append(f"| {r.method} | 0 | no slice in common | — |")
            continue
        p = "—" if np.isnan(r.p_better) else f"{r.p_better:.2f} [{r.p_low:.2f}, {r.p_high:.2f}]"
        lines.append(
            f"| {r.method} | {r.slices} | {r.iqm:.1f} [{r.iqm_low:.1f}, {r.iqm_high:.1f}] | {p} |"
        )
    return lines


def _data_label(run: Run) -> str:
    """The demonstrations of a run as a panel names them: file and selection."""
    data = run.data
    name = Path(str(data["source"]).split(" [", 1)[0]).name
    return name if data["selection"] == "all" else f"{name} [{data['selection']}]"


def plot(
    runs: Runs, path: str | Path | None = None, *, metric: Metric = "return", title: str = ""
) -> Any:
    """Learning curves: one panel per task slice, one line per method (mean over seeds of each
    member's mean episode ``metric``, band: the std over seeds). Saved to ``path`` (its suffix,
    default .png) and the path returned; without ``path``, the matplotlib figure."""
    from poil import plotting

    curves: dict[tuple[str, str], list[tuple[str, Any]]] = {}
    for label, run in labelled(runs):
        cfg = run.config
        frame = run.curves()
        settings = {json.dumps(m["hparams"], sort_keys=True): m["hparams"] for m in run.members}
        for hparams in settings.values():
            rows = frame
            for k, v in run.own_names(hparams).items():
                rows = rows[rows[k] == v]
            slice_key = (cfg.task, _data_label(run))
            curves.setdefault(slice_key, []).append((run.label(hparams, label), rows))
    plt = plotting.pyplot()
    n = len(curves)
    fig, axes = plt.subplots(1, n, figsize=(5.0 * n, 3.8), squeeze=False)
    for ax, ((task, selection), lines) in zip(axes[0], sorted(curves.items()), strict=True):
        for name, rows in sorted(lines, key=lambda x: x[0]):
            plotting.band(ax, rows["step"], rows[f"{metric}_mean"], rows[f"{metric}_std"], name)
        ax.set(title=f"{task} · {selection}", xlabel="gradient steps")
        ax.set_ylabel("normalised score" if metric == "score" else "return")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    if path is None:
        return fig
    path = Path(path)
    suffix = path.suffix or ".png"
    return plotting.save(fig, path.with_suffix(suffix), (suffix,))[0]
