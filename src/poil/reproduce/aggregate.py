"""Robust aggregates across tasks (Agarwal et al., NeurIPS 2021): IQM with stratified-bootstrap
95% intervals, and the probability of improvement of one method over another.

Written here rather than taken from ``rliable`` (which pulls in arch, pandas and seaborn): both
statistics are a few lines. Inputs are normalised scores (D4RL references) so tasks are
comparable; one score per (task slice, seed), the last-10 headline.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import numpy as np

LEVEL = 0.95
"""The intervals' confidence level unless a caller sets another (the tables', the claims')."""


def iqm(scores: np.ndarray) -> float:
    """Interquartile mean: the mean of the middle 50% of all scores (trimmed 25% each side)."""
    x = np.sort(np.asarray(scores, np.float64).ravel())
    n = len(x)
    lo, hi = int(np.floor(0.25 * n)), int(np.ceil(0.75 * n))
    return float(x[lo:hi].mean()) if hi > lo else float(x.mean())


def stratified_bootstrap_ci(
    per_task: list[np.ndarray], stat=iqm, reps: int = 2000, seed: int = 0, level: float = LEVEL
) -> tuple[float, float, float]:
    """(statistic, low, high): seeds are resampled with replacement within each task."""
    rng = np.random.default_rng(seed)
    point = stat(np.concatenate(per_task))
    draws = np.empty(reps)
    for i in range(reps):
        draws[i] = stat(np.concatenate([t[rng.integers(0, len(t), len(t))] for t in per_task]))
    a = (1.0 - level) / 2.0
    return point, float(np.quantile(draws, a)), float(np.quantile(draws, 1.0 - a))


def format_ci(point_lo_hi: tuple[float, float, float] | list[float]) -> str:
    """(point, low, high) as "point [low, high]", one decimal (the tables' form)."""
    point, lo, hi = point_lo_hi
    return f"{point:.1f} [{lo:.1f}, {hi:.1f}]"


def probability_of_improvement(x: list[np.ndarray], y: list[np.ndarray]) -> float:
    """P(X > Y), averaged over tasks: per task the Mann-Whitney probability over seed pairs
    (ties count one half)."""
    probs = []
    for a, b in zip(x, y, strict=True):
        a, b = np.asarray(a)[:, None], np.asarray(b)[None, :]
        probs.append(float(np.mean((a > b) + 0.5 * (a == b))))
    return float(np.mean(probs))


def probability_of_improvement_ci(
    x: list[np.ndarray], y: list[np.ndarray], reps: int = 2000, seed: int = 0, level: float = LEVEL
) -> tuple[float, float, float]:
    """(P(X > Y), low, high): ``probability_of_improvement`` with its stratified-bootstrap
    interval, X's seeds and Y's resampled with replacement within each task, independently (as
    rliable's interval of the probability of improvement). Each draw is the statistic of
    ``probability_of_improvement`` on the resampled seeds, all draws of a task at once."""
    rng = np.random.default_rng(seed)
    draws = np.zeros(reps)
    for a, b in zip(x, y, strict=True):
        a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
        xa = a[rng.integers(0, len(a), (reps, len(a)))][:, :, None]
        yb = b[rng.integers(0, len(b), (reps, len(b)))][:, None, :]
        draws += np.mean((xa > yb) + 0.5 * (xa == yb), axis=(1, 2))
    draws /= len(x)
    q = (1.0 - level) / 2.0
    point = probability_of_improvement(x, y)
    return point, float(np.quantile(draws, q)), float(np.quantile(draws, 1.0 - q))


def _scores_by_method(rows: list[dict[str, Any]], metric: str) -> dict[str, dict[tuple, list]]:
    """method -> (task, selection) -> the seeds' values of ``metric``."""
    by: dict[str, dict[tuple, list[float]]] = defaultdict(lambda: defaultdict(list))
    for r in rows:
        if r["metric"] == metric:
            by[r["method"]][(r["task"], r["selection"])].append(r["value"])
    return by


def aggregates(
    rows: list[dict[str, Any]], reference: str, metric: str = "last10_score"
) -> dict[str, Any]:
    """Per method: IQM [95% CI] over the (task slice, seed) scores, and P(reference > method),
    over only the task slices every method has (a partial table compares like with like;
    ``slices`` lists them, empty when no slice has every method yet)."""
    by = _scores_by_method(rows, metric)
    common = sorted(set.intersection(*(set(s) for s in by.values()))) if by else []
    out: dict[str, Any] = {
        "metric": metric,
        "reference": reference,
        "slices": common,
        "all_slices": len(set().union(*(set(s) for s in by.values()))) if by else 0,
        "methods": {},
    }
    if not common:
        return out
    for method, slices in by.items():
        point, lo, hi = stratified_bootstrap_ci([np.asarray(slices[k]) for k in common])
        entry = {"iqm": point, "ci95": [lo, hi]}
        if method != reference and reference in by:
            entry["p_reference_better"] = probability_of_improvement(
                [np.asarray(by[reference][k]) for k in common],
                [np.asarray(slices[k]) for k in common],
            )
        out["methods"][method] = entry
    return out


def _compare(
    by: dict[str, dict[tuple, list]], a: str, b: str, level: float = LEVEL
) -> dict[str, Any] | None:
    shared = sorted(set(by.get(a, {})) & set(by.get(b, {})))
    if not shared:
        return None
    xs = [np.asarray(by[a][k]) for k in shared]
    ys = [np.asarray(by[b][k]) for k in shared]
    return {
        "slices": shared,
        "reference_iqm": stratified_bootstrap_ci(xs, level=level),
        "iqm": stratified_bootstrap_ci(ys, level=level),
        "p_reference_better": probability_of_improvement(xs, ys),
        "p_reference_better_ci": probability_of_improvement_ci(xs, ys, level=level),
    }


def compare(
    rows: list[dict[str, Any]], a: str, b: str, metric: str = "last10_score", level: float = LEVEL
) -> dict[str, Any] | None:
    """``a`` against ``b`` over the task slices both have: ``a``'s IQM with its interval
    (``reference_iqm``), ``b``'s (``iqm``) and P(a > b), alone and with its interval
    (``p_reference_better_ci``: (point, low, high)), each interval at ``level``; None while
    they share no slice."""
    return _compare(_scores_by_method(rows, metric), a, b, level)


def pairwise(
    rows: list[dict[str, Any]], reference: str, metric: str = "last10_score"
) -> dict[str, dict[str, Any]]:
    """Per method other than the reference: ``compare(reference, method)``. Where
    ``aggregates`` waits for every method, this compares each one with the reference as soon
    as they share a slice."""
    by = _scores_by_method(rows, metric)
    if reference not in by:
        return {}
    out = {}
    for method in by:
        if method != reference and (entry := _compare(by, reference, method)) is not None:
            out[method] = entry
    return out
