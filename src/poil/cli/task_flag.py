"""``--task`` and ``--raw-env``: a task's own gymnasium id means the task unless ``--raw-env``
(``poil.envs.tasks.resolve_task``), for every command that takes a task."""

from __future__ import annotations

import sys
from dataclasses import dataclass


@dataclass(frozen=True)
class RawEnv:
    """Whether a gymnasium id given to --task stays a task of its own."""

    raw_env: bool = False
    """Keep a gymnasium id given to --task as gymnasium registers it (its episode length and
    ending, no reference scores) instead of the poil task it is the environment of
    (AdroitHandPen-v1 is task pen: 100 steps, ends when the pen drops)."""


def task_name(name: str, raw_env: bool, announce: bool = False) -> str:
    """The name of the task ``--task name`` means; ``announce`` prints, to stderr, the note
    of a gymnasium id taken for its task (once per command: the handler announces)."""
    from poil.envs.tasks import resolve_task

    task, note = resolve_task(name, raw_env)
    if announce and note:
        print(f"poil: {note}", file=sys.stderr)
    return task.name
