"""A run directory: the record of what it trains (``config.json``), the comparison a second
start makes with it, the lock that keeps two processes apart, the checkpoint it resumes from.
``poil train`` and ``poil expert train`` both keep their runs in one."""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from poil.io import atomic_write_text, json_text, try_lock
from poil.train.checkpoint import load_checkpoint, save_checkpoint
from poil.validation import ConfigError

CONFIG_FILE = "config.json"
CHECKPOINT_FILE = "checkpoint.npz"


class RunExistsError(RuntimeError):
    """The run directory already holds a run with a different config, or needs --resume."""


class RunLockedError(RunExistsError):
    """Another process is training in the run directory now."""


class RunDir:
    """One run's directory. ``what`` names the run in messages ("a run", "an expert run")."""

    def __init__(self, path: str | Path, what: str = "a run") -> None:
        self.path = Path(path)
        self.what = what
        self.config_path = self.path / CONFIG_FILE
        self.checkpoint_path = self.path / CHECKPOINT_FILE

    def record(self) -> dict[str, Any] | None:
        """The ``config.json`` record, or None before the run's first start."""
        if not self.config_path.exists():
            return None
        return json.loads(self.config_path.read_text())

    def check(self, same_config: bool | None, resume: bool, finished: bool = False) -> None:
        """Refuse, before any work, a path that is a file, a record of another config
        (``same_config`` False: the caller compares, its config has its own equality) and an
        unfinished run without ``resume`` (a finished one, ``finished``, is only read)."""
        if self.path.exists() and not self.path.is_dir():
            raise ConfigError(f"--out {self.path}: expected a run directory, found a file")
        if same_config is False:
            raise RunExistsError(
                f"{self.path} holds {self.what} with a different config; use another --out"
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

    def load(self, template: Any) -> tuple[Any, dict[str, Any]] | None:
        """The checkpoint's (state shaped like ``template``, metadata), or None if none yet."""
        if not self.checkpoint_path.exists():
            return None
        return load_checkpoint(self.checkpoint_path, template)

    def save(self, state: Any, meta: dict[str, Any]) -> None:
        save_checkpoint(self.checkpoint_path, state, meta)
