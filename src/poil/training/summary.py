"""A run's headline numbers from its evaluations and metrics: the summary (per member and per
hyper-parameter setting, the mean of the last ``LAST_K`` evaluations), the evaluation rows it
is made from, and the members that diverged or collapsed."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from poil.envs.tasks import Task
from poil.training.config import Member, TrainConfig, selection_label, setting_flags

LAST_K = 10
"""The headline (``last_k_return``) averages a member's last this many evaluations, or every
one of them when the run has fewer (``last_k`` in the summary says how many)."""

COLLAPSE_MARGIN = 0.05
"""A member's mean log-std this close to the clamp ``log_std_max`` counts as at the clamp."""


def evaluation_rows(task: Task, members: list[Member], step: int, result) -> list[dict[str, Any]]:
    """One row per member and episode of an evaluation (the run's evaluation records)."""
    rows = []
    for m, member in enumerate(members):
        for e in range(result.returns.shape[1]):
            ret = float(result.returns[m, e])
            score = task.normalized_score(ret)
            rows.append(
                {
                    "step": step,
                    "member": m,
                    "seed": member.seed,
                    **member.hparams,
                    "episode": e,
                    "return": ret,
                    "score": None if score is None else float(score),
                    "length": int(result.lengths[m, e]),
                }
            )
    return rows


def diverged_members(metrics_rows: list[dict[str, Any]]) -> set[int]:
    """Members with a non-finite chunk mean of any metric (the loss turned NaN or infinite)."""
    return {
        r["member"]
        for r in metrics_rows
        if any(isinstance(v, float) and not np.isfinite(v) for v in r.values())
    }


def summarize(
    cfg: TrainConfig,
    task: Task,
    members: list[Member],
    eval_rows: list[dict[str, Any]],
    metrics_rows: list[dict[str, Any]] = (),
) -> dict[str, Any]:
    """Per-member headline numbers and their mean and std (population, ddof=0) over seeds; a
    member whose training metrics turned non-finite is marked ``diverged``."""
    diverged = diverged_members(list(metrics_rows))
    per_member = []
    for m, member in enumerate(members):
        rows = [r for r in eval_rows if r["member"] == m]
        steps = sorted({r["step"] for r in rows})
        curve = np.array([np.mean([r["return"] for r in rows if r["step"] == s]) for s in steps])
        k = min(LAST_K, len(curve))
        last_k = float(np.mean(curve[-k:]))
        score = task.normalized_score(last_k)
        per_member.append(
            {
                "member": m,
                "algo": cfg.algo,
                "task": cfg.task,
                "dataset": cfg.dataset,
                "selection": selection_label(cfg.traj, cfg.demos),
                "seed": member.seed,
                "hparams": member.hparams,
                "last_k": k,
                "last_k_return": last_k,
                "last_k_score": None if score is None else float(score),
                "final_return": float(curve[-1]),
                "best_return": float(curve.max()),
                "best_step": int(steps[int(curve.argmax())]),
                "last_k_steps": steps[-k:],
                "diverged": m in diverged,
            }
        )
    groups = []
    keys = sorted({json.dumps(m["hparams"], sort_keys=True) for m in per_member})
    for key in keys:
        group = [m for m in per_member if json.dumps(m["hparams"], sort_keys=True) == key]
        entry: dict[str, Any] = {"hparams": json.loads(key), "seeds": [m["seed"] for m in group]}
        entry["diverged_seeds"] = [m["seed"] for m in group if m["diverged"]]
        entry["last_k"] = group[0]["last_k"]
        for metric in ("last_k_return", "last_k_score", "final_return", "best_return"):
            values = [m[metric] for m in group if m[metric] is not None]
            if values:
                entry[metric] = {"mean": float(np.mean(values)), "std": float(np.std(values))}
        groups.append(entry)
    k = per_member[0]["last_k"] if per_member else 0
    evaluated = {r["step"] for r in eval_rows}
    collapsed = collapsed_members(list(metrics_rows), cfg.log_std_max, evaluated)
    return {
        "algo": cfg.algo,
        "task": cfg.task,
        "env_id": task.env_id,
        "setting": setting_flags(cfg),
        "reference_scores": task.reference_scores,
        "headline": (
            f"last_k_return: mean over the last {k} evaluations of the mean episode return "
            f"(last_k = {k}: the last {LAST_K}, or every evaluation when a run has fewer)"
        ),
        "std": "population std (ddof=0) over seeds, of each group's members",
        "members": per_member,
        "groups": groups,
        "warnings": [] if not collapsed else [collapse_warning(collapsed, cfg.log_std_max)],
    }


def collapsed_members(
    metrics_rows: list[dict[str, Any]], log_std_max: float, steps: set[int] | None = None
) -> dict[int, dict[str, Any]]:
    """Members in POIL's collapse, each with its first metrics row (at one of ``steps``; any
    step when None) that shows it: a preference loss (``preference_accuracy`` among its
    metrics) at accuracy 1.0 with the mean log-std within ``COLLAPSE_MARGIN`` of its clamp
    ``log_std_max``. The policy has spread out until its own samples are unlikely: the loss
    is won without imitating."""
    found: dict[int, dict[str, Any]] = {}
    for r in metrics_rows:
        if r["member"] in found or (steps is not None and r["step"] not in steps):
            continue
        accuracy, log_std = r.get("preference_accuracy"), r.get("log_std")
        if accuracy is None or log_std is None:
            continue
        if accuracy >= 1.0 and log_std >= log_std_max - COLLAPSE_MARGIN:
            found[r["member"]] = r
    return found


def collapse_warning(collapsed: dict[int, dict[str, Any]], log_std_max: float) -> str:
    """The one line that says which members ``collapsed_members`` found, and the cure."""
    first, *others = sorted(collapsed)
    row = collapsed[first]
    also = f" (also member(s) {', '.join(map(str, others))})" if others else ""
    return (
        f"member {first}: log-std at its clamp ({row['log_std']:.2f} of {float(log_std_max)}) with "
        f"preference accuracy {row['preference_accuracy']:.1f} at step {row['step']}{also}: "
        "POIL's collapse (the policy spreads out to make its own samples unlikely); a BC term "
        "(--bc-weight 1) or the tanh head (--head tanh) prevents it"
    )
