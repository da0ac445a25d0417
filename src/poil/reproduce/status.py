"""``poil status``: where an experiment stands, read from its store and run directories only.

Nothing is written and no lock is taken (taking a run directory's lock, even for a moment,
would make a process starting that group leave it to "another process"), so a group being
trained shows as started, with the time since its run directory last logged a chunk.
"""

from __future__ import annotations

import math
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from poil.reproduce.experiments import SCALES, Group, Scale, get_experiment, groups
from poil.reproduce.refresh import holds, stored_groups
from poil.reproduce.storage import Storage, node_name, read_node_record
from poil.reproduce.work import group_dir, group_id
from poil.training.run_dir import RunDir

State = Literal["done", "started", "queued"]


@dataclass(frozen=True)
class GroupStatus:
    group: Group
    state: State
    step: int
    """Last step a chunk was logged at (the total when done, 0 when queued)."""
    total: int
    members: int
    core_s: float | None
    """Training and evaluation seconds x cores: measured so far (None: no timing records)."""
    idle_s: float | None
    """Started: seconds since the run directory last logged a chunk."""
    prepare_s: float | None = None
    """Done: seconds its data preparation took (MCNN's memories; None: none recorded)."""
    prepared: bool = False
    """Its data preparation is behind it (done, or its prepared data in its run directory)."""
    node: str | None = None
    """Started on a Ray cluster: the node its run directory last named (``NODE_FILE``)."""

    @property
    def algo(self) -> str:
        return self.group.cells[0].algo


def members_of(group: Group, seeds: int) -> int:
    return math.prod(len(v) for v in group.grid.values()) * seeds


def last_step(run_dir: Path) -> int:
    """The highest step the run's timings record (a line being appended now is skipped)."""
    steps = [t["step"] for t in RunDir(run_dir).timings() if isinstance(t.get("step"), int)]
    return max(steps, default=0)


def experiment_status(
    experiment: str,
    scale: str,
    work: str | Path = "runs/reproduce",
    results: str | Path = "results",
    now: float | None = None,
    storage: Storage | None = None,
) -> list[GroupStatus]:
    """Every group of ``experiment`` at ``scale``: done (in its store or another experiment's,
    or finished in its run directory and not yet stored), started (a run directory with
    progress) or queued. ``storage`` (``poil reproduce --storage``): where the run directories
    of the groups not yet back in ``work`` are read (what status needs of them only)."""
    exp = get_experiment(experiment)
    if scale not in SCALES:
        raise ValueError(f"scale: expected one of {sorted(SCALES)}, got {scale!r}")
    sc = SCALES[scale]
    now = time.time() if now is None else now
    stores = stored_groups(results, scale)
    own = stores.pop(experiment, {})  # first, then the others (``poil reproduce`` adopts theirs)
    out = []
    view = Path(tempfile.mkdtemp(prefix="poil-status-")) if storage is not None else None
    try:
        for group in groups(exp.cells):
            run_dir = group_dir(Path(work), scale, group)
            stored = _stored_entry(group, run_dir, own, stores) is not None
            if view is not None and not stored and not run_dir.exists():
                storage.status_view(scale, [group_id(group)], view)
                run_dir = group_dir(view, scale, group)
            out.append(_group_status(group, run_dir, sc, own, stores, now))
    finally:
        if view is not None:
            shutil.rmtree(view, ignore_errors=True)
    return out


def _stored_entry(group: Group, run_dir: Path, own: dict, stores: dict) -> dict | None:
    """The provenance entry of the store (its own first) that holds ``group``, if any."""
    candidates = (own.get(group.key), *(g.get(group.key) for g in stores.values()))
    return next((e for e in candidates if holds(e, run_dir)), None)


def _group_status(
    group: Group, run_dir: Path, sc: Scale, own: dict, stores: dict, now: float
) -> GroupStatus:
    members = members_of(group, sc.seeds)
    entry = _stored_entry(group, run_dir, own, stores)
    run = RunDir(run_dir)
    if entry is not None or run.is_finished():
        if entry is not None and entry.get("wall_s") is not None:
            core_s = entry["wall_s"] * entry.get("cpu_cores", 1)
        else:
            core_s = run.wall_seconds()
        prepare_s = entry.get("prepare_s") if entry is not None else None
        if prepare_s is None:
            prepare_s = run.prepare_seconds()
        return GroupStatus(
            group, "done", sc.steps, sc.steps, members, core_s, None, prepare_s, prepared=True
        )
    if run_dir.exists():
        last = run.timing_path if run.timing_path.exists() else run_dir
        node = read_node_record(run_dir)
        return GroupStatus(
            group,
            "started",
            last_step(run_dir),
            sc.steps,
            members,
            run.wall_seconds(),
            max(0.0, now - last.stat().st_mtime),
            prepared=run.prepared_path.exists(),
            node=None if node is None else node_name(node),
        )
    return GroupStatus(group, "queued", 0, sc.steps, members, None, None)


def member_step_rates(statuses: list[GroupStatus]) -> dict[tuple, float]:
    """Core-seconds per member-step of the done groups with timing, by (algorithm, task,
    members), by (algorithm, task) and by (algorithm, "") over every task; a group listed twice
    (two experiments share it) counts once. The width matters: a member-step costs less in a
    wide group (one program steps every member; ``results/fig2/reduced``'s 105-member groups
    ran at about half the time per member-step of six-member ones)."""
    sums: dict[tuple, list[float]] = {}
    seen: set[str] = set()
    for s in statuses:
        if s.state == "done" and s.core_s and group_id(s.group) not in seen:
            seen.add(group_id(s.group))
            work = s.members * s.total
            task = s.group.cells[0].task
            for key in ((s.algo, task, s.members), (s.algo, task), (s.algo, "")):
                acc = sums.setdefault(key, [0.0, 0.0])
                acc[0] += s.core_s
                acc[1] += work
    return {k: c / w for k, (c, w) in sums.items()}


PREPARE = "prepare"
"""First element of a rate key for data preparation: (PREPARE, algorithm, task, demonstrations)
holds the seconds a done group's preparation took, (PREPARE, algorithm, task) the seconds per
squared demonstration of the largest demonstration count measured."""


def preparation_rates(statuses: list[GroupStatus]) -> dict[tuple, float]:
    """Seconds the done groups' data preparation took (:data:`PREPARE`), whatever their scale:
    a group's data, hence its preparation, does not depend on it. Per squared demonstration,
    since MCNN's memory building searches M = memory_frac x N nodes for each of N rows: taken
    from the largest demonstration count measured, since a small one's time is mostly what does
    not grow with N (door: 7 s for 100 demonstrations would put 4000 at 3 h; 146 s for 2000
    puts it at 10 min)."""
    exact: dict[tuple, list[float]] = {}
    for s in statuses:
        if s.state == "done" and s.prepare_s is not None:
            cell = s.group.cells[0]
            exact.setdefault((PREPARE, s.algo, cell.task, cell.demos), []).append(s.prepare_s)
    out = {k: max(v) for k, v in exact.items()}
    largest: dict[tuple, tuple[int, float]] = {}
    for (_, algo, task, demos), seconds in out.items():
        key = (PREPARE, algo, task)
        if demos and demos > largest.get(key, (0, 0.0))[0]:
            largest[key] = (demos, seconds)
    return out | {k: seconds / demos**2 for k, (demos, seconds) in largest.items()}


def prepare_s_left(s: GroupStatus, rates: dict[tuple, float]) -> float:
    """Estimated seconds (on one core) of data preparation still ahead of a group: the measured
    time of the same algorithm, task and demonstration count, else scaled from the same
    algorithm and task by the squared demonstration count (0: behind it, or nothing measured)."""
    if s.state == "done" or s.prepared:
        return 0.0
    cell = s.group.cells[0]
    seconds = rates.get((PREPARE, s.algo, cell.task, cell.demos))
    if seconds is None and cell.demos:
        seconds = rates.get((PREPARE, s.algo, cell.task), 0.0) * cell.demos**2
    return seconds or 0.0


def estimate_rates(
    same_scale: list[GroupStatus], every_scale: list[GroupStatus]
) -> dict[tuple, float]:
    """The rates a scale's remaining time is estimated with: its own finished groups'
    (:func:`member_step_rates`), and for a width that no finished group of an algorithm has at
    this scale, that width's (algorithm, task, members) rate from another scale. The width
    matters more than the scale there: a member-step cost about half as much in
    ``results/fig2/reduced``'s 105-member groups as in six-member ones. The preparation times
    (:func:`preparation_rates`) come from every scale."""
    own = member_step_rates(same_scale)
    here = {(s.algo, s.members) for s in same_scale if s.state == "done" and s.core_s}
    lent = {
        k: v
        for k, v in member_step_rates(every_scale).items()
        if len(k) == 3 and (k[0], k[2]) not in here
    }
    return lent | own | preparation_rates(every_scale)


def core_s_left(s: GroupStatus, rates: dict[tuple, float]) -> float | None:
    """Estimated core-seconds a group still needs: its data preparation
    (:func:`prepare_s_left`) and its training (:func:`train_core_s_left`; None: no rate)."""
    train = train_core_s_left(s, rates)
    return None if train is None else train + prepare_s_left(s, rates)


def train_core_s_left(s: GroupStatus, rates: dict[tuple, float]) -> float | None:
    """Estimated core-seconds of training a group still needs: its remaining member-steps at
    the measured rate of the same algorithm, task and width, else of the same algorithm and
    task, else of the algorithm (None: no rate to go by)."""
    if s.state == "done":
        return 0.0
    task = s.group.cells[0].task
    rate = rates.get((s.algo, task, s.members))
    if rate is None:
        rate = rates.get((s.algo, task), rates.get((s.algo, "")))
    return None if rate is None else rate * s.members * (s.total - s.step)


def remaining_core_s(statuses: list[GroupStatus], rates: dict[tuple, float]) -> tuple[float, int]:
    """Estimated core-seconds the unfinished groups still need (:func:`core_s_left`), and how
    many unfinished groups have no rate to go by."""
    total, unknown = 0.0, 0
    for s in statuses:
        left = core_s_left(s, rates)
        if left is None:
            unknown += 1
        else:
            total += left
    return total, unknown


def queue_line(parts: list[tuple[str, list[GroupStatus], dict[tuple, float]]]) -> str:
    """One line over several experiments, each given as (scale, its statuses, its rates): the
    groups not done, a group two of them share at one scale counted once, and the estimated
    core-hours they need (what `scripts/reproduce_paper.sh --status` ends with)."""
    seen: set[tuple[str, str]] = set()
    left, core_s, unknown = 0, 0.0, 0
    for scale, statuses, rates in parts:
        fresh = []
        for s in statuses:
            key = (scale, group_id(s.group))
            if s.state != "done" and key not in seen:
                seen.add(key)
                fresh.append(s)
        more_s, more_unknown = remaining_core_s(fresh, rates)
        left, core_s, unknown = left + len(fresh), core_s + more_s, unknown + more_unknown
    head = f"All {len(parts)} experiments: {left} groups left (shared ones counted once)"
    return f"{head}; {estimate_text(left, core_s, unknown)}."


def estimate_text(unfinished: int, core_s: float, unknown: int) -> str:
    """What is left, in words: nothing, no estimate (no unfinished group has a rate), or the
    core-hours, with the groups that have no rate to go by."""
    if not unfinished:
        return "nothing left"
    if unknown == unfinished:
        return "no estimate of the time left"
    extra = f" besides {unknown} group(s) of an algorithm with no finished group" if unknown else ""
    return f"about {core_s / 3600:.1f} core-hours left{extra}"


def scale_statuses(scale: str, work: str | Path, results: str | Path) -> list[GroupStatus]:
    """The groups of every experiment with a store at ``scale`` (``"*"``: at every scale): the
    measured times the estimate of one experiment's remaining time can draw on."""
    out = []
    for prov in sorted(Path(results).glob(f"*/{scale}/provenance.json")):
        try:
            out += experiment_status(prov.parent.parent.name, prov.parent.name, work, results)
        except ValueError:  # a store of an experiment this version no longer has
            continue
    return out


def _ago(seconds: float) -> str:
    return f"{seconds / 60:.0f} min ago" if seconds >= 60 else f"{seconds:.0f} s ago"


def render_status(
    experiment: str,
    scale: str,
    statuses: list[GroupStatus],
    rates: dict[tuple[str, str], float] | None = None,
) -> str:
    """Markdown: a line of totals, then one row per group (unfinished first). ``rates``: the
    time per member-step to estimate with (default: measured on ``statuses``' own groups)."""
    count = {st: sum(s.state == st for s in statuses) for st in ("done", "started", "queued")}
    done_s = sum(s.core_s or 0.0 for s in statuses if s.state == "done")
    rates = member_step_rates(statuses) if rates is None else rates
    left, unknown = remaining_core_s(statuses, rates)
    unfinished = len(statuses) - count["done"]
    estimate = estimate_text(unfinished, left, unknown)
    if unfinished and unknown == unfinished:
        estimate += " (no finished group of their algorithms)"
    elif unfinished:
        estimate += " (from finished groups' time per member-step)"
    missing = get_experiment(experiment).missing_methods
    lines = [
        f"{experiment} at scale {scale}: {count['done']} of {len(statuses)} groups done "
        f"({done_s / 3600:.2f} core-hours), {count['started']} started, {count['queued']} "
        f"queued; {estimate}." + (f" Not implemented: {', '.join(missing)}." if missing else ""),
        "",
        "| state | methods | task | data | members | progress | core-hours |",
        "|---|---|---|---|---|---|---|",
    ]
    order = {"started": 0, "queued": 1, "done": 2}
    for s in sorted(statuses, key=lambda s: order[s.state]):
        cell = s.group.cells[0]
        progress = f"{s.step} / {s.total}"
        if s.state == "started" and s.idle_s is not None:
            progress += f", last logged {_ago(s.idle_s)}"
        if s.state == "started" and s.node is not None:
            progress += f", on {s.node}"
        hours = "—" if s.core_s is None else f"{s.core_s / 3600:.2f}"
        methods = ", ".join(dict.fromkeys(c.method for c in s.group.cells))
        lines.append(
            f"| {s.state} | {methods} | {cell.task} | {cell.selection} | {s.members} | "
            f"{progress} | {hours} |"
        )
    return "\n".join(lines) + "\n"
