"""Each member's latest and best-evaluated policy, kept in the run directory as the run goes."""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import numpy as np

from poil.data import policy_file as policy_files
from poil.envs.tasks import Task
from poil.nets.policy import PolicySpec
from poil.provenance import provenance
from poil.training.config import Member, TrainConfig
from poil.training.run_dir import RunDir


class PolicyKeeper:
    """Keeps every member's policy beside the checkpoint and each member's best-evaluated one
    (by mean evaluation return), in the ``poil-policy/1`` format of :mod:`poil.policy`: the run
    needs no dataset to be evaluated, loaded or exported."""

    def __init__(
        self,
        run: RunDir,
        cfg: TrainConfig,
        task: Task,
        spec: PolicySpec,
        members: list[Member],
        eval_rows: list[dict[str, Any]],
    ) -> None:
        self.run = run
        self.meta = {
            "algo": cfg.algo,
            "task": cfg.task,
            "env_id": task.env_id,
            "obs_dim": spec.obs_dim,
            "act_dim": spec.act_dim,
            "config": cfg.to_json(),
            "members": [dataclasses.asdict(m) for m in members],
            "provenance": provenance(),
        }
        n = len(members)
        self.best = np.full(n, -np.inf)
        self.best_steps: list[int | None] = [None] * n
        for m in range(n):  # a resumed run: its evaluations so far
            by_step: dict[int, list[float]] = {}
            for r in eval_rows:
                if r["member"] == m:
                    by_step.setdefault(r["step"], []).append(r["return"])
            for s, values in sorted(by_step.items()):
                if np.mean(values) > self.best[m]:
                    self.best[m], self.best_steps[m] = float(np.mean(values)), s
        self.best_params = None
        best_file = run.policies_path("best")
        if best_file.exists() and any(s is not None for s in self.best_steps):
            self.best_params, _ = policy_files.read_policies(best_file)
        self.dirty = False

    def evaluated(self, params: Any, returns: np.ndarray) -> None:
        """After an evaluation at the current step: members that beat their best so far."""
        better = np.asarray(returns) > self.best
        if not better.any():
            return
        current = jax.tree.map(np.asarray, params)
        if self.best_params is None:
            self.best_params = jax.tree.map(np.copy, current)
        else:
            self.best_params = jax.tree.map(
                lambda b, c: np.where(better.reshape((-1,) + (1,) * (c.ndim - 1)), c, b),
                self.best_params,
                current,
            )
        self.best = np.where(better, returns, self.best)
        self.better = better
        self.dirty = True

    def save(self, params: Any, step: int) -> None:
        n = len(self.meta["members"])
        policy_files.save_policies(
            self.run.policies_path("last"),
            jax.tree.map(np.asarray, params),
            {**self.meta, "which": "last", "steps": [step] * n},
        )
        if self.dirty:
            for m in np.flatnonzero(self.better):
                self.best_steps[m] = step
            policy_files.save_policies(
                self.run.policies_path("best"),
                self.best_params,
                {
                    **self.meta,
                    "which": "best",
                    "steps": self.best_steps,
                    "best_returns": self.best.tolist(),
                },
            )
            self.dirty = False
