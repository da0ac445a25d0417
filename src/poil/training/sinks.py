"""Where a run's scalars go besides its metrics file (always written): TensorBoard event files
under the run directory, or Weights & Biases (offline unless ``WANDB_MODE=online``).

The same values as the metrics file and the evaluations, per member, under namespaced tags
(:func:`tag`): ``loss/total``, ``policy/log_std``, ``eval/return``, ``eval/score``,
``eval/length``, and every other metric under its algorithm's family: ``pref/accuracy``,
``pref/logp_expert``, ``pref/logp_agent`` for the preference losses (POIL, DPO, ORPO, RRHF,
SimPO, SLiC-HF), ``bc/logp_expert`` for BC and its variants, ``odice/logp_expert``,
``iq_learn/...`` and so on (the metrics file keeps the metrics' own names).
A resumed run rewrites its TensorBoard event files from the checkpoint's records, so that they
hold every point once, as an uninterrupted run's do.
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
SHARED_TAGS = {"loss": "loss/total", "log_std": "policy/log_std"}
"""Metrics every algorithm that has them means alike: the loss it minimises, the policy's mean
log-std."""
PREFERENCE_LOSSES = ("poil", "dpo", "orpo", "rrhf", "simpo", "slic_hf")
"""Algorithms whose loss prefers the expert's action to the policy's own (``pref/`` tags)."""
FAMILIES = {**dict.fromkeys(PREFERENCE_LOSSES, "pref"), "bc_mse": "bc", "bc_ent": "bc"}
"""Each algorithm's tag namespace where it is not the algorithm's own name."""
PREF_TAGS = {"preference_accuracy": "pref/accuracy"}


def tag(name: str, algo: str) -> str:
    """The namespaced tag of ``algo``'s metrics-file field ``name``."""
    if name in SHARED_TAGS:
        return SHARED_TAGS[name]
    family = FAMILIES.get(algo, algo)
    if family == "pref" and name in PREF_TAGS:
        return PREF_TAGS[name]
    return f"{family}/{name}"


EVENT_FILES = "events.out.tfevents.*"


class TensorBoardSink:
    """One event-file directory per member: ``<run>/tensorboard/member_<k>``, written anew at
    every start (:meth:`restore` puts back what the checkpoint holds): a resumed run's events
    then hold each (tag, step) once, with the value an uninterrupted run has. (A purge step would
    leave TensorBoard to drop what the run redoes, but it drops the checkpoint's own step too,
    and more when event files of two processes sort out of order.)"""

    def __init__(self, run_dir: Path, members: int) -> None:
        try:
            from tensorboardX import SummaryWriter
        except ImportError as e:
            raise ConfigError(
                "--log tensorboard: needs tensorboardX (pip install 'poil[tensorboard]')"
            ) from e
        self.writers = []
        for m in range(members):
            directory = run_dir / "tensorboard" / f"member_{m}"
            for old in directory.glob(EVENT_FILES):
                old.unlink()
            self.writers.append(SummaryWriter(str(directory)))

    def log(self, step: int, member: int, values: dict[str, float]) -> None:
        for name, value in values.items():
            self.writers[member].add_scalar(name, value, step)

    restore = log

    def flush(self) -> None:
        for w in self.writers:
            w.flush()

    def close(self) -> None:
        for w in self.writers:
            w.close()


class WandbSink:
    """One W&B run for the whole run directory, member ``k``'s tags under ``member_<k>/``."""

    def __init__(self, run_dir: Path, config: dict[str, Any]) -> None:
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

    def restore(self, step: int, member: int, values: dict[str, float]) -> None:
        """A point the run logged before its checkpoint: the resumed W&B run holds it already."""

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
    """The sinks of one run (possibly none); errors while writing become a warning. ``config``:
    the run's config (``TrainConfig.to_json``), whose algorithm names the tags."""

    def __init__(self, kind: LogKind, run_dir: Path, members: int, config: dict[str, Any]) -> None:
        check_log(kind)
        self.algo = config["algo"]
        self.sinks: list[Any] = []
        if kind == "tensorboard":
            self.sinks.append(TensorBoardSink(run_dir, members))
        elif kind == "wandb":
            self.sinks.append(WandbSink(run_dir, config))

    def _each(self, method: str, *args: Any) -> None:
        for sink in list(self.sinks):
            try:
                getattr(sink, method)(*args)
            except Exception as e:  # a log sink never stops training
                print(f"poil: {type(sink).__name__} stopped: {e}", file=sys.stderr)
                self.sinks.remove(sink)

    def metrics(self, row: dict[str, Any], method: str = "log") -> None:
        """A metrics-file row (step, member, chunk means)."""
        values = {
            tag(k, self.algo): float(v) for k, v in row.items() if k not in ("step", "member")
        }
        self._each(method, row["step"], row["member"], values)

    def evaluation(
        self,
        step: int,
        member: int,
        ret: float,
        score: float | None,
        length: float,
        method: str = "log",
    ) -> None:
        """A member's evaluation: mean return, normalised score (None: no reference scores)
        and mean episode length."""
        values = {"eval/return": ret, "eval/length": length}
        if score is not None:
            values["eval/score"] = score
        self._each(method, step, member, values)

    def restore(self, metrics: list[dict[str, Any]], evaluations: list[tuple]) -> None:
        """What a resumed run logged before its checkpoint: its metrics rows and evaluations
        (``evaluation``'s arguments), each in step order."""
        for row in metrics:
            self.metrics(row, "restore")
        for evaluation in evaluations:
            self.evaluation(*evaluation, method="restore")

    def flush(self) -> None:
        self._each("flush")

    def close(self) -> None:
        self._each("close")
