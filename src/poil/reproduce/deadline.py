"""``poil reproduce --deadline``: start only the groups that will finish in time.

A sitting with a known end (a batch job's wall-time limit, a machine lent for some hours)
loses the group in flight when it ends if its run directory does not outlive it. Checked
before each group starts, the measured time per member-step (the rates ``poil status``
estimates with) says whether the group would finish before the deadline; one that would not
is left, untouched, to a later run, and the sitting's end goes to the groups that fit.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable
from datetime import datetime
from pathlib import Path

from poil.devices import available_cores
from poil.reproduce.experiments import SCALES, Group
from poil.reproduce.status import (
    GroupStatus,
    estimate_rates,
    experiment_status,
    last_step,
    members_of,
    prepare_s_left,
    scale_statuses,
    train_core_s_left,
)
from poil.reproduce.work import group_dir
from poil.training.run_dir import RunDir

MARGIN = 1.25
"""The training estimate times this: the rates leave out compilation, and a resume repeats up
to one evaluation interval."""
SLACK_S = 180.0
"""Seconds added to every estimate: start-up, loading the data, the last evaluation's write."""
_SPAN = re.compile(r"(?:(\d+)h)?(?:(\d+)m)?(?:(\d+)s)?")


def parse_deadline(text: str, now: float | None = None) -> float:
    """The deadline as epoch seconds, from an ISO-8601 time (``2026-12-19T02:40``: local time
    unless it names its zone) or a span from ``now`` (``90m``, ``2h``, ``2h30m``, ``45s``)."""
    now = time.time() if now is None else now
    span = _SPAN.fullmatch(text.strip())
    if text.strip() and span is not None and any(span.groups()):
        hours, minutes, seconds = (int(g or 0) for g in span.groups())
        return now + 3600 * hours + 60 * minutes + seconds
    try:
        return datetime.fromisoformat(text.strip()).timestamp()
    except ValueError:
        raise ValueError(
            f"deadline: expected an ISO-8601 time (e.g. 2026-12-19T02:40) or a span from now "
            f"(e.g. 90m, 2h30m), got {text!r}"
        ) from None


def deadline_check(
    deadline: float,
    experiment: str,
    scale: str,
    work: str | Path,
    results: str | Path,
    cores: int | None = None,
    clock: Callable[[], float] = time.time,
) -> Callable[[Group], str | None]:
    """A check for ``reproduce(fits=...)``: for a group about to start, None if it should
    finish before ``deadline`` (or nothing measured says how long it trains), else why not.
    The estimate is its training's (× MARGIN, over ``cores``: those it trains on, default the
    ones this process may run on), its data preparation's still ahead (one core) and SLACK_S."""
    sc = SCALES[scale]
    own = experiment_status(experiment, scale, work, results)
    rates = estimate_rates(
        own + scale_statuses(scale, work, results), scale_statuses("*", work, results)
    )
    cores = cores or available_cores()

    def check(group: Group) -> str | None:
        # The last step the run's timings record; a resume starts from the checkpoint, at most one
        # evaluation interval earlier (a tenth of a full-scale run: within MARGIN).
        run_dir = group_dir(Path(work), scale, group)
        step = last_step(run_dir)
        state = "started" if step else "queued"
        status = GroupStatus(
            group,
            state,
            step,
            sc.steps,
            members_of(group, sc.seeds),
            None,
            None,
            prepared=RunDir(run_dir).prepared_path.exists(),
        )
        train = train_core_s_left(status, rates)
        if train is None:
            return None
        need = MARGIN * train / cores + prepare_s_left(status, rates) + SLACK_S
        remaining = deadline - clock()
        if need <= remaining:
            return None
        return (
            f"about {need / 60:.0f} min to finish from step {step}, "
            f"{max(remaining, 0.0) / 60:.0f} min left before the deadline"
        )

    return check
