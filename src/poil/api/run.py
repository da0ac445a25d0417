"""``Run``: a ``poil train`` run directory read as tables (pandas DataFrames) and policies.

The files are :mod:`poil.training.run_dir`'s; nothing here writes to them. Every standard
deviation over seeds is the population one (ddof = 0), as the summary and the tables compute it
(pandas' ``DataFrame.std`` defaults to ddof = 1).
"""

from __future__ import annotations

import json
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from poil.training.config import TrainConfig, hparams_label
from poil.training.run_dir import METRICS_FILE, RunDir, with_last_k_names

if TYPE_CHECKING:
    import pandas as pd

    from poil.policy import Policy


class Run:
    """A run directory: its config, evaluations, summary and policies.

    ``poil.train`` returns one; ``poil.load_run(path)`` opens one already on disk (finished,
    or interrupted: the tables then hold what it has evaluated so far).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._dir = RunDir(self.path)
        self._record = self._dir.required_record()

    @property
    def config(self) -> TrainConfig:
        """The run's :class:`~poil.training.config.TrainConfig`."""
        return TrainConfig.from_json(self._record["config"])

    @property
    def finished(self) -> bool:
        return self._dir.is_finished()

    @property
    def data(self) -> dict[str, Any]:
        """What the run was trained on: ``source``, ``selection``, ``episodes``,
        ``transitions``, ``episode_returns`` and ``sha256`` (the content's digest)."""
        return dict(self._record["data"])

    @property
    def members(self) -> list[dict[str, Any]]:
        """Each member's seed and hyper-parameters (record names), in member order."""
        return list(self._record["members"])

    def own_names(self, hparams: dict[str, float]) -> dict[str, float]:
        """Hyper-parameters under the algorithm's own names (``bc_weight``, not ``lam``)."""
        params = self.config.params
        return {params.own_name(k): v for k, v in hparams.items()}

    @cached_property
    def summary(self) -> dict[str, Any]:
        """The summary a finished run wrote (its headline keys as today's)."""
        if not self.finished:
            raise RuntimeError(
                f"{self.path}: not finished (resume it: poil.train(..., resume=True))"
            )
        return with_last_k_names(self._dir.read_summary())

    @property
    def evaluations(self) -> pd.DataFrame:
        """Every evaluated episode, one row each: member, seed, the member's hyper-parameters
        (own names), step, episode, return, score (normalised; NaN where the task has no
        reference scores) and length."""
        import pandas as pd

        hp_names = list(self.own_names(self.members[0]["hparams"])) if self.members else []
        rows = []
        for r in self._dir.eval_rows():
            m = int(r["member"])
            member = self.members[m]
            score = r.get("score")
            rows.append(
                {
                    "member": m,
                    "seed": int(member["seed"]),
                    **self.own_names(member["hparams"]),
                    "step": int(r["step"]),
                    "episode": int(r["episode"]),
                    "return": float(r["return"]),
                    "score": float(score) if score not in (None, "") else np.nan,
                    "length": int(r["length"]),
                }
            )
        columns = ["member", "seed", *hp_names, "step", "episode", "return", "score", "length"]
        return pd.DataFrame(rows, columns=columns)

    @property
    def metrics(self) -> pd.DataFrame:
        """The training metrics, one row per member and chunk (the metrics file)."""
        import pandas as pd

        path = self.path / METRICS_FILE
        lines = path.read_text().splitlines() if path.exists() else []
        return pd.DataFrame([json.loads(line) for line in lines if line.strip()])

    @property
    def results(self) -> pd.DataFrame:
        """One row per member of a finished run: seed, hyper-parameters, ``last_k`` (how many
        evaluations the headline averages), ``last_k_return``, ``last_k_score``,
        ``final_return``, ``best_return``, ``best_step``, ``diverged``."""
        import pandas as pd

        keys = ("last_k", "last_k_return", "last_k_score", "final_return", "best_return")
        rows = [
            {
                "member": m["member"],
                "seed": m["seed"],
                **self.own_names(m["hparams"]),
                **{k: m.get(k) for k in keys},
                "best_step": m.get("best_step"),
                "diverged": m.get("diverged", False),
            }
            for m in self.summary["members"]
        ]
        return pd.DataFrame(rows)

    def table(self) -> pd.DataFrame:
        """The run's results per hyper-parameter setting: mean and std over seeds (population
        std, ddof = 0) of the headline return and score, the seeds, and ``last_k``."""
        import pandas as pd

        out = []
        for g in self.summary["groups"]:
            entry: dict[str, Any] = {**self.own_names(g["hparams"]), "seeds": len(g["seeds"])}
            entry["last_k"] = g.get("last_k")
            for metric, name in (("last_k_return", "return"), ("last_k_score", "score")):
                stats = g.get(metric) or {}
                entry[f"{name}_mean"] = stats.get("mean", np.nan)
                entry[f"{name}_std"] = stats.get("std", np.nan)
            out.append(entry)
        return pd.DataFrame(out)

    def curves(self) -> pd.DataFrame:
        """The learning curve of each hyper-parameter setting: per evaluated step, the mean
        and std over seeds (ddof = 0) of each member's mean episode return and score."""
        ev = self.evaluations
        keys = [c for c in ev.columns if c not in ("member", "seed", "step", "episode")]
        keys = [c for c in keys if c not in ("return", "score", "length")]
        per_member = ev.groupby(["member", *keys, "step"], as_index=False)[["return", "score"]]
        per_member = per_member.mean()
        grouped = per_member.groupby([*keys, "step"], as_index=False)
        curves = grouped.agg(
            return_mean=("return", "mean"),
            return_std=("return", lambda x: float(np.std(x))),
            score_mean=("score", "mean"),
            score_std=("score", lambda x: float(np.std(x))),
            seeds=("member", "count"),
        )
        return curves

    def _record_names(self, hparams: dict[str, float] | None) -> dict[str, float] | None:
        if hparams is None:
            return None
        params = self.config.params
        own = {k if k in params.declared() else params.own_name(k): v for k, v in hparams.items()}
        return {params.record_name(k): v for k, v in own.items()}

    def policy(
        self,
        member: int | None = None,
        *,
        seed: int | None = None,
        hparams: dict[str, float] | None = None,
        which: str = "last",
    ) -> Policy:
        """One member's policy (``poil.load_policy``): by member index, or by seed and (where
        the run trains several settings) ``hparams`` (``{"bc_weight": 1.0}``); ``which`` =
        "last" or "best" (its best-evaluated checkpoint)."""
        from poil.policy import load_policy

        found = self._record_names(hparams)
        return load_policy(self.path, member, seed=seed, hparams=found, which=which)

    def export(
        self,
        out: str | Path,
        member: int | None = None,
        *,
        seed: int | None = None,
        hparams: dict[str, float] | None = None,
        which: str = "last",
    ) -> Path:
        """One member's policy as a self-contained ``poil-policy/1`` file (``poil export``),
        chosen as :meth:`policy` chooses."""
        from poil.policy import export_policy

        found = self._record_names(hparams)
        return export_policy(self.path, out, member, seed=seed, hparams=found, which=which)

    def label(self, hparams: dict[str, float] | None = None, name: str | None = None) -> str:
        """The name tables give this run: ``name`` (default: its directory's name), with the
        hyper-parameters of a member's setting that vary across the run's members."""
        name = name if name is not None else self.path.name
        varying = {k for k in hparams or {} if len({m["hparams"].get(k) for m in self.members}) > 1}
        if not varying:
            return name
        shown = {k: v for k, v in hparams.items() if k in varying}
        return f"{name} ({hparams_label(self.config.algo, shown)})"

    def __repr__(self) -> str:
        cfg = self.config
        state = "finished" if self.finished else "not finished"
        return (
            f"Run({cfg.algo} on {cfg.task}, {len(self.members)} member(s), {cfg.steps} steps, "
            f"{state}, {self.path})"
        )


def load_run(path: str | Path) -> Run:
    """The run in directory ``path`` (``poil train --out``, ``poil.train(out=...)``)."""
    return Run(path)
