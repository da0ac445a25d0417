"""A run directory and every file in it: the record of what it trains, the comparison a second
start makes with it, the lock that keeps two processes apart, the checkpoint it resumes from,
and the files written from it. ``poil train`` and ``poil expert train`` both keep their runs in
one; no other module spells a run file's name.

A run holds ``config.json`` (the record), ``checkpoint.npz`` (the whole training state and every
record so far, written atomically at each evaluation), ``metrics.jsonl`` (chunk means per
member) and ``eval.csv`` (one row per step x member x episode), both rewritten from the
checkpoint's records so an interrupted run resumed ends with the same files and numbers as an
uninterrupted one; ``timing.jsonl`` (wall times), ``prepared.npz`` for algorithms that build
something from the data first (MCNN's memories), each member's policies (``policies.npz``,
``policies_best.npz``) and, when finished, ``summary.json``; ``poil eval`` adds
``eval_latest.json``.
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from poil.io import atomic_write_text, csv_text, json_text, try_lock
from poil.training.checkpoint import load_checkpoint, save_checkpoint
from poil.validation import ConfigError

CONFIG_FILE = "config.json"
CHECKPOINT_FILE = "checkpoint.npz"
METRICS_FILE = "metrics.jsonl"
EVAL_FILE = "eval.csv"
SUMMARY_FILE = "summary.json"
"""Written last: a run directory holding it has finished (``RunDir.is_finished``)."""
PREPARED_FILE = "prepared.npz"
"""The algorithm's prepared data (MCNN's memories), kept so a resumed run does not build it."""
TIMING_FILE = "timing.jsonl"
"""Wall times, apart from the reproducible records: ``{"step", "train_s"[, "eval_s"]}`` per
chunk, and ``{"prepare_s"}`` once the data preparation was built (not read from its cache)."""
POLICY_FILES = {"last": "policies.npz", "best": "policies_best.npz"}
"""Each member's latest and best-evaluated policy (``poil.data.policy_file``'s format)."""
EVAL_LATEST_FILE = "eval_latest.json"


class RunExistsError(RuntimeError):
    """The run directory already holds a run with a different config, or needs --resume."""


class RunNotFoundError(ValueError):
    """A path given as a run directory holds no run."""


class RunLockedError(RunExistsError):
    """Another process is training in the run directory now."""


class RunDir:
    """One run's directory. ``what`` names the run in messages ("a run", "an expert run")."""

    def __init__(self, path: str | Path, what: str = "a run") -> None:
        self.path = Path(path)
        self.what = what
        self.config_path = self.path / CONFIG_FILE
        self.checkpoint_path = self.path / CHECKPOINT_FILE
        self.summary_path = self.path / SUMMARY_FILE
        self.eval_path = self.path / EVAL_FILE
        self.metrics_path = self.path / METRICS_FILE
        self.timing_path = self.path / TIMING_FILE
        self.prepared_path = self.path / PREPARED_FILE
        self.eval_latest_path = self.path / EVAL_LATEST_FILE

    def policies_path(self, which: str = "last") -> Path:
        """The file of each member's ``which`` ("last" or "best") policy."""
        if which not in POLICY_FILES:
            raise ValueError(f"which: expected 'last' or 'best', got {which!r}")
        return self.path / POLICY_FILES[which]

    def record(self) -> dict[str, Any] | None:
        """The ``config.json`` record, or None before the run's first start."""
        if not self.config_path.exists():
            return None
        return json.loads(self.config_path.read_text())

    def required_record(self) -> dict[str, Any]:
        """The ``config.json`` record of a run that must be there (``poil eval``, ``poil
        export``): a ``RunNotFoundError`` naming the path when it is not a run directory."""
        record = self.record() if self.path.is_dir() else None
        if record is None:
            kind = "no such folder" if not self.path.exists() else f"no {CONFIG_FILE}"
            if self.path.is_file():
                kind = "a file"
            raise RunNotFoundError(f"{self.path} is not {self.what} directory ({kind})")
        return record

    def check(
        self,
        same_config: bool | None,
        resume: bool,
        finished: bool = False,
        differences: tuple[str, ...] = (),
    ) -> None:
        """Refuse, before any work, a path that is a file, a record of another config
        (``same_config`` False: the caller compares, its config has its own equality; the
        message names its ``differences``) and an unfinished run without ``resume`` (a
        finished one, ``finished``, is only read)."""
        if self.path.exists() and not self.path.is_dir():
            raise ConfigError(f"--out {self.path}: expected a run directory, found a file")
        if same_config is False:
            which = f" ({'; '.join(differences)})" if differences else ""
            raise RunExistsError(
                f"{self.path} holds {self.what} with a different config{which}; use another --out"
            )
        if same_config and not finished and self.checkpoint_path.exists() and not resume:
            raise RunExistsError(
                f"{self.path} holds an unfinished run: pass --resume to continue it"
            )

    def create(self) -> None:
        """Make the directory (a clear error when it cannot be made or written)."""
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise ConfigError(
                f"--out {self.path}: cannot make the run directory ({e.strerror})"
            ) from e
        if not os.access(self.path, os.W_OK):
            raise ConfigError(f"--out {self.path}: the run directory is not writable")

    @contextmanager
    def locked(self) -> Iterator[None]:
        """Hold the run's lock for the block; RunLockedError if another process holds it."""
        lock = try_lock(self.path / ".lock")
        if lock is None:
            raise RunLockedError(f"{self.path} is being trained by another process")
        try:
            yield
        finally:
            lock.close()

    def write_record(self, record: dict[str, Any]) -> None:
        """Write ``config.json`` at the run's first start (a resumed run keeps its own)."""
        if not self.config_path.exists():
            atomic_write_text(self.config_path, json_text(record, indent=2))

    def extend(self, record: dict[str, Any]) -> None:
        """The run goes on to more steps: ``record`` (its record with the longer config)
        replaces ``config.json``, and a finished run's summary goes first, so that a process
        stopped between the two leaves an unfinished run of the old length."""
        self.summary_path.unlink(missing_ok=True)
        atomic_write_text(self.config_path, json_text(record, indent=2))

    def load(self, template: Any) -> tuple[Any, dict[str, Any]] | None:
        """The checkpoint's (state shaped like ``template``, metadata), or None if none yet."""
        if not self.checkpoint_path.exists():
            return None
        return load_checkpoint(self.checkpoint_path, template)

    def save(self, state: Any, meta: dict[str, Any]) -> None:
        save_checkpoint(self.checkpoint_path, state, meta)

    def write_records(self, metrics: list[dict[str, Any]], evals: list[dict[str, Any]]) -> None:
        """``metrics.jsonl`` and ``eval.csv`` from the records kept in the checkpoint."""
        atomic_write_text(self.metrics_path, "".join(json_text(r) + "\n" for r in metrics))
        atomic_write_text(self.eval_path, csv_text(evals))

    def eval_rows(self) -> list[dict[str, str]]:
        """``eval.csv``'s rows as written (values are strings)."""
        with open(self.eval_path, newline="") as f:
            return list(csv.DictReader(f))

    def is_finished(self) -> bool:
        """Whether the run trained to the end (its summary is written last)."""
        return self.summary_path.exists()

    def read_summary(self) -> dict[str, Any]:
        """The summary of a finished run (``is_finished``), under today's names whenever it
        was written (:func:`with_last_k_names`)."""
        return with_last_k_names(json.loads(self.summary_path.read_text()))

    def write_summary(self, summary: dict[str, Any]) -> None:
        atomic_write_text(self.summary_path, json_text(summary, indent=2))

    def append_timing(self, record: dict[str, Any]) -> None:
        # Wall times vary between runs, so they live apart from the reproducible records.
        with self.timing_path.open("a") as f:
            f.write(json.dumps(record) + "\n")

    def timings(self) -> list[dict[str, Any]]:
        """``timing.jsonl``'s records so far (a line being appended right now is left out)."""
        if not self.timing_path.exists():
            return []
        out = []
        for line in self.timing_path.read_text().splitlines():
            try:
                out.append(json.loads(line))
            except ValueError:
                continue
        return out

    def prepare_seconds(self) -> float | None:
        """Seconds the run's data preparation took when it was built (None: none recorded)."""
        found = None
        for t in self.timings():
            try:
                found = float(t["prepare_s"])
            except (ValueError, KeyError, TypeError):
                continue
        return found

    def wall_seconds(self) -> float | None:
        """Training + evaluation seconds summed from ``timing.jsonl`` (the data preparation
        apart: :meth:`prepare_seconds`). A chunk that took more than 3x the run's median chunk
        (the process was paused with SIGSTOP for a measurement; the first chunk's compilation)
        counts as the median, so that pauses do not inflate the figure."""
        if not self.timing_path.exists():
            return None
        train: dict[int, float] = {}
        evals: dict[int, float] = {}
        for t in self.timings():
            if "step" not in t:
                continue
            train[t["step"]] = t["train_s"]  # a resumed chunk counts once
            if "eval_s" in t:
                evals[t["step"]] = t["eval_s"]

        def robust_sum(values: list[float]) -> float:
            if not values:
                return 0.0
            median = float(np.median(values))
            return sum(v if v <= 3 * median else median for v in values)

        return robust_sum(list(train.values())) + robust_sum(list(evals.values()))


OLD_HEADLINE_NAMES = {
    "last10_return": "last_k_return",
    "last10_score": "last_k_score",
    "eval_steps_in_last10": "last_k_steps",
}
"""The headline's keys in summaries written before they said how many evaluations they average
(``last_k``), and their names now."""


def with_last_k_names(summary: dict[str, Any]) -> dict[str, Any]:
    """``summary`` with the headline keys of older summaries (``last10_return``,
    ``last10_score``, ``eval_steps_in_last10``) under today's names, and ``last_k`` (how many
    evaluations the headline averages) added; a summary of today's as it is."""
    members = summary.get("members", [])
    if not any("last10_return" in m for m in members):
        return summary

    def renamed(entry: dict[str, Any]) -> dict[str, Any]:
        return {OLD_HEADLINE_NAMES.get(k, k): v for k, v in entry.items()}

    members = [renamed(m) for m in members]
    for m in members:
        m.setdefault("last_k", len(m.get("last_k_steps", [])))
    ks = {json.dumps(m["hparams"], sort_keys=True): m["last_k"] for m in members}
    groups = [
        {**renamed(g), "last_k": ks.get(json.dumps(g["hparams"], sort_keys=True))}
        for g in summary.get("groups", [])
    ]
    return {**summary, "members": members, "groups": groups}
