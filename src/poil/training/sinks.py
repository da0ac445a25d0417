"""Where a run's scalars go besides its metrics file (always written): TensorBoard event files
under the run directory, or Weights & Biases (offline unless ``WANDB_MODE=online``).

The same values as the metrics file and the evaluations, per member, under namespaced tags
(:func:`tag`): ``loss/total``, ``pref/accuracy``, ``pref/logp_expert``, ``policy/log_std``,
``eval/return``, ``eval/score``, ``eval/length``, and ``train/<name>`` for any other metric.
A sink that cannot start (its package missing) is an error before training starts; one that
fails while writing never stops the training.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any, Literal

from poil.validation import ConfigError

LogKind = Literal["none", "tensorboard", "wandb"]
TAGS = {
    "loss": "loss/total",
    "preference_accuracy": "pref/accuracy",
    "logp_expert": "pref/logp_expert",
    "logp_agent": "pref/logp_agent",
    "log_std": "policy/log_std",
}


def tag(name: str) -> str:
    """The namespaced tag of a metrics-file field."""
    return TAGS.get(name, f"train/{name}")


class TensorBoardSink:
    """One event-file directory per member: ``<run>/tensorboard/member_<k>``."""

    def __init__(self, run_dir: Path, members: int, resume_step: int) -> None:
        try:
            from tensorboardX import SummaryWriter
        except ImportError as e:
            raise ConfigError(
                "--log tensorboard: needs tensorboardX (pip install 'poil[tensorboard]')"
            ) from e
        self.writers = [
            SummaryWriter(
                str(run_dir / "tensorboard" / f"member_{m}"),
                purge_step=resume_step or None,  # a resumed run replaces what it redoes
            )
            for m in range(members)
        ]

    def log(self, step: int, member: int, values: dict[str, float]) -> None:
        for name, value in values.items():
            self.writers[member].add_scalar(name, value, step)

    def flush(self) -> None:
        for w in self.writers:
            w.flush()

    def close(self) -> None:
        for w in self.writers:
            w.close()


class WandbSink:
    """One W&B run for the whole run directory, member ``k``'s tags under ``member_<k>/``."""

    def __init__(self, run_dir: Path, config: dict[str, Any], resume_step: int) -> None:
        try:
            import wandb
        except ImportError as e:
            raise ConfigError("--log wandb: needs wandb (pip install 'poil[wandb]')") from e
        os.environ.setdefault("WANDB_MODE", "offline")  # never block on a closed network
        os.environ.setdefault("WANDB_SILENT", "true")
        self.run = wandb.init(
            project=os.environ.get("WANDB_PROJECT", "poil"),
            dir=str(run_dir),
            name=run_dir.name,
            id=run_dir.name.replace("/", "-")[:64],
            resume="allow",
            config=config,
        )
        self.pending: dict[int, dict[str, float]] = {}

    def log(self, step: int, member: int, values: dict[str, float]) -> None:
        row = self.pending.setdefault(step, {})
        row.update({f"member_{member}/{k}": v for k, v in values.items()})

    def flush(self) -> None:
        for step in sorted(self.pending):
            self.run.log(self.pending[step], step=step)
        self.pending.clear()

    def close(self) -> None:
        self.flush()
        self.run.finish()


def check_log(kind: str) -> None:
    """``--log``'s value and its package, before anything is made."""
    if kind not in ("none", "tensorboard", "wandb"):
        raise ConfigError(f"--log: expected none, tensorboard or wandb, got {kind!r}")
    package, extra = {
        "tensorboard": ("tensorboardX", "tensorboard"),
        "wandb": ("wandb", "wandb"),
    }.get(kind, (None, None))
    if package is not None:
        import importlib.util

        if importlib.util.find_spec(package) is None:
            raise ConfigError(f"--log {kind}: needs {package} (pip install 'poil[{extra}]')")


class Sinks:
    """The sinks of one run (possibly none); errors while writing become a warning."""

    def __init__(
        self,
        kind: LogKind,
        run_dir: Path,
        members: int,
        config: dict[str, Any],
        resume_step: int = 0,
    ) -> None:
        check_log(kind)
        self.sinks: list[Any] = []
        if kind == "tensorboard":
            self.sinks.append(TensorBoardSink(run_dir, members, resume_step))
        elif kind == "wandb":
            self.sinks.append(WandbSink(run_dir, config, resume_step))

    def _each(self, method: str, *args: Any) -> None:
        for sink in list(self.sinks):
            try:
                getattr(sink, method)(*args)
            except Exception as e:  # a log sink never stops training
                print(f"poil: {type(sink).__name__} stopped: {e}", file=sys.stderr)
                self.sinks.remove(sink)

    def metrics(self, row: dict[str, Any]) -> None:
        """A metrics-file row (step, member, chunk means)."""
        values = {tag(k): float(v) for k, v in row.items() if k not in ("step", "member")}
        self._each("log", row["step"], row["member"], values)

    def evaluation(
        self, step: int, member: int, ret: float, score: float | None, length: float
    ) -> None:
        values = {"eval/return": ret, "eval/length": length}
        if score is not None:
            values["eval/score"] = score
        self._each("log", step, member, values)

    def flush(self) -> None:
        self._each("flush")

    def close(self) -> None:
        self._each("close")
