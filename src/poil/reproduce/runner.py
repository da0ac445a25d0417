"""``poil reproduce``: run an experiment's groups, resumably, and keep a tidy results store.

Layout: the work directory (default ``runs/reproduce``) holds one ``poil train`` run directory
per group, ``<work>/<scale>/<hash of the group's key and grid>``: a group two experiments share
(Table 1's BC runs are also the Gaussian-head BC of ``table1_heads``) trains once, and once its
run directory is gone the other experiment takes its rows from the first one's store. The results
directory (default ``results``) holds ``<experiment>/<scale>/results.csv`` (tidy rows, rebuilt
from the finished run directories after every group, so a kill at any moment loses only the
unfinished group's last chunk and never duplicates a row) and ``provenance.json``. Data is
collected once with ``poil collect`` into the Minari root and reused. The parts: the work
directory's layout (:mod:`~poil.reproduce.work`), the data (:mod:`~poil.reproduce.data`), the
store's refresh (:mod:`~poil.reproduce.refresh`) and its portable provenance
(:mod:`~poil.reproduce.portable`); the Ray executor is :mod:`~poil.reproduce.cluster`.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path

from poil.data.expert_files import experts_folder
from poil.devices import ONE_CORE, CpuLayout, apply_layout, current_layout
from poil.provenance import code_digest, cpu_description, package_versions
from poil.reproduce.data import ensure_data
from poil.reproduce.experiments import (
    SCALES,
    Group,
    Scale,
    get_experiment,
    groups,
)
from poil.reproduce.model import method_named
from poil.reproduce.refresh import PROVENANCE_FILE, refresh_store, store_layout
from poil.reproduce.storage import StorageSpec
from poil.reproduce.store import store_dir, store_path
from poil.reproduce.work import group_dir
from poil.training.run import TrainConfig, train
from poil.training.run_dir import RunLockedError
from poil.validation import ConfigError


def train_config(group: Group, scale: Scale, dataset: str) -> TrainConfig:
    cell = group.cells[0]
    demos = scale.demos_trained(cell.demos)
    # A record: the experiments name every field as runs record them (poil.algos.params).
    return TrainConfig.from_json(
        {
            "algo": cell.algo,
            "task": cell.task,
            "dataset": dataset,
            "traj": cell.traj,
            "demos": demos,
            "steps": scale.steps,
            "seeds": scale.seeds,
            "eval_every": scale.eval_every,
            "eval_dense_every": scale.eval_dense_every,
            "eval_dense_window": scale.eval_dense_window,
            "eval_episodes": scale.eval_episodes,
            "head": cell.head,
            **{k: tuple(v) for k, v in group.grid.items()},
            **dict(cell.options),
        }
    )


def run_group(
    group: Group,
    scale: Scale,
    dataset: str,
    run_dir: str,
    layout: CpuLayout | None = None,
    pin: bool = False,
    on_checkpoint: Callable[[], None] | None = None,
) -> float:
    """Train one group to the end (resuming it if it was interrupted); returns the wall time.
    The unit of work of both executors. ``layout``: give this process that layout first (a
    fresh Ray worker: ``poil.devices.apply_layout``), so that the group's numbers are the
    store's, pinned to cores no other group holds (``pin``) or to its first allowed ones;
    ``on_checkpoint``: see ``poil.training.run.train``."""
    if layout is not None:
        apply_layout(layout, claim=pin)
    t0 = time.perf_counter()
    train(
        train_config(group, scale, dataset),
        run_dir,
        resume=True,
        progress=False,
        on_checkpoint=on_checkpoint,
    )
    return time.perf_counter() - t0


def select(
    todo: list[Group], experiment: str, tasks: tuple[str, ...], methods: tuple[str, ...]
) -> list[Group]:
    """The groups with one of ``tasks`` and a cell of one of ``methods`` (empty: all). A group
    trains whole (its cells share one program), so asking for one of its methods runs them all."""
    named = {c.method for g in todo for c in g.cells}
    methods = tuple(method_named(m, named) for m in methods)
    for asked, known, what in (
        (tasks, {c.task for g in todo for c in g.cells}, "task"),
        (methods, named, "method"),
    ):
        if unknown := sorted(set(asked) - known):
            raise ValueError(
                f"{experiment}: unknown {what} {unknown}: expected some of {sorted(known)}"
            )
    return [
        g
        for g in todo
        if (not tasks or g.cells[0].task in tasks)
        and (not methods or any(c.method in methods for c in g.cells))
    ]


def _run_local(
    todo: list[Group],
    dirs: list[str],
    sc: Scale,
    experts: Path | None,
    root: Path | None,
    finished: Callable[[int, float], None],
    progress: bool,
    fits: Callable[[Group], str | None] | None = None,
    resumable: bool = False,
) -> None:
    """Train ``todo`` here, one group after the other. Several processes may work through one
    queue (one per core): a group another process is training is left to it, and a group whose
    data another process is collecting waits until the groups whose data is free have run.
    ``fits``: asked before a group starts; a reason returned leaves the group to a later run,
    or, ``resumable``, until every group that fits has run: it then starts all the same."""
    elsewhere: list[str] = []
    after: list[int] = []

    def attempt(i: int, wait: bool, check: bool = True) -> bool:
        if check and fits is not None and (why := fits(todo[i])) is not None:
            if resumable:
                after.append(i)
                print(
                    f"after the groups that fit: {todo[i].key} ({why}; it resumes in a "
                    "later run from its checkpoint)",
                    flush=True,
                )
            else:
                print(f"left to a later run: {todo[i].key} ({why})", flush=True)
            return True
        dataset = ensure_data(todo[i].cells[0], sc, experts, root, wait=wait)
        if dataset is None:
            return False
        if progress:
            print(f"[{i + 1}/{len(todo)}] {todo[i].key}", flush=True)
        try:
            finished(i, run_group(todo[i], sc, dataset, dirs[i]))
        except RunLockedError:
            elsewhere.append(todo[i].key)
        return True

    for i in [i for i in range(len(todo)) if not attempt(i, wait=False)]:
        attempt(i, wait=True)
    for i in after:
        attempt(i, wait=True, check=False)
    if elsewhere and progress:
        print(f"left to the processes training them: {elsewhere}", flush=True)


def reproduce(
    experiment: str,
    scale: str = "smoke",
    *,
    experts: str | Path | None = None,
    work: str | Path = "runs/reproduce",
    results: str | Path = "results",
    data_root: str | Path | None = None,
    only_tasks: tuple[str, ...] = (),
    only_methods: tuple[str, ...] = (),
    executor: str = "local",
    address: str | None = None,
    task_cpus: int = 1,
    pin: bool = True,
    storage: StorageSpec | None = None,
    task_gpus: float = 0.0,
    progress: bool = True,
    command: str | None = None,
    render_each: bool = False,
    fits: Callable[[Group], str | None] | None = None,
    resumable: bool = False,
    layout: CpuLayout | None = None,
) -> Path:
    """Run every group of ``experiment`` at ``scale`` (finished groups are skipped, interrupted
    ones resume); returns the results store's path. ``render_each``: rewrite the table and the
    plots with the store after every group, so that results/ stays consistent mid-run.

    ``layout`` (``poil.devices.CpuLayout``): what every group trains with, the store's own
    (a store is refused another: the device count and XLA's threads change rounding in the
    last float bits, which a long run turns into other numbers). The local executor trains in
    this process, which must have it (``poil reproduce`` gives it one first; default: the
    layout it has); Ray tasks are given it (default: one device, one thread).

    ``executor="ray"``: each group is a Ray task on the cluster at ``address`` (None: a local
    instance, or the one already initialised), with ``task_cpus`` CPUs. The nodes need
    share no disk with this process (``poil.reproduce.cluster``: what moves where); ``storage``
    keeps every group's run directory where any node resumes it. The cluster and the storage
    are checked before any data is collected or any group starts. ``task_gpus``: GPUs per
    task (a fraction shares one), for a cluster with GPU nodes.

    ``fits`` (local executor): asked before each group starts; a reason returned (a string)
    leaves that group, untouched, to a later run (``poil.reproduce.deadline.deadline_check``);
    ``resumable`` (the run directories outlive this process's sitting): to the end of this run
    instead, after every group that fits, where it starts anyway and resumes later.
    """
    exp = get_experiment(experiment)
    if scale not in SCALES:
        raise ValueError(f"scale: expected one of {sorted(SCALES)}, got {scale!r}")
    if executor not in ("local", "ray"):
        raise ValueError(f"executor: expected 'local' or 'ray', got {executor!r}")
    if fits is not None and executor != "local":
        raise ValueError("fits (a deadline): the local executor only; Ray starts tasks later")
    if storage is not None and executor != "ray":
        raise ValueError(
            "--storage: with --executor ray only (the local executor's run directories are --work)"
        )
    if layout is None:
        layout = ONE_CORE if executor == "ray" else current_layout()
    elif executor == "local" and layout != (here := current_layout()):
        raise ValueError(
            f"layout: this process has {here.describe() if here else 'no CPU backend'}, asked "
            f"{layout.describe()} (poil.devices.apply_layout before JAX starts)"
        )
    check_layout(results, experiment, scale, layout)
    if executor == "ray" and layout is not None and task_cpus < layout.xla_threads:
        raise ValueError(
            f"--task-cpus {task_cpus}: the layout {layout.describe()} needs {layout.xla_threads}"
        )
    sc = SCALES[scale]
    todo = select(groups(exp.cells), exp.name, only_tasks, only_methods)
    root = None if data_root is None else Path(data_root)
    opened = None
    if executor == "ray":  # bad storage or cluster: refused before any work
        if storage is not None:
            opened = storage.open()
            opened.probe()
        from poil.reproduce.cluster import connect

        connect(address, task_cpus, task_gpus)

    def refresh() -> set[str]:
        """Rebuild the store and provenance from every finished group of the experiment, so
        that a run of some methods keeps the others' rows, and two processes working on one
        experiment (a lock orders them) each write everything either has finished. Returns
        the keys of the groups the store holds."""
        return refresh_store(experiment, scale, work, results, command, render=render_each)

    stored = refresh()
    # Groups that finished before are in the store now: only the others run (and refresh it),
    # and only their data is collected.
    todo = [g for g in todo if g.key not in stored]
    dirs = [str(group_dir(Path(work), scale, g)) for g in todo]

    def finished(i: int, wall: float) -> None:
        refresh()
        if progress:
            print(f"done {todo[i].key} ({wall:.0f} s)", flush=True)

    if executor == "local":
        _run_local(
            todo, dirs, sc, experts_folder(experts), root, finished, progress, fits, resumable
        )
    else:
        from poil.reproduce.cluster import run_on_cluster

        run_on_cluster(
            todo,
            dirs,
            sc,
            experts_folder(experts),
            root,
            finished,
            task_cpus,
            pin,
            opened,
            task_gpus,
            layout,
        )
    return store_path(results, experiment, scale)


def check_layout(
    results: str | Path, experiment: str, scale: str, layout: CpuLayout | None
) -> None:
    """Refuse to add groups of another layout to a store (before any work)."""
    stored = store_layout(results, experiment, scale)
    if stored is not None and layout is not None and stored != layout:
        raise ConfigError(
            f"{store_dir(results, experiment, scale) / PROVENANCE_FILE}: layout: its groups "
            f"trained with {stored.describe()}, this run would use {layout.describe()}; "
            "numbers of two layouts differ, so write it to another --results"
        )


def check_group(
    experiment: str,
    scale: str,
    gid: str,
    *,
    experts: str | Path | None = None,
    results: str | Path = "results",
    data_root: str | Path | None = None,
    out: Callable[[str], None] = print,
) -> bool:
    """Rerun the stored group whose run directory is named ``gid`` in a scratch work directory,
    in this process (which has the store's layout: ``poil reproduce --check``), and compare its
    rows with the store's, row by row; returns whether all are equal. The store is not
    touched."""
    import tempfile

    from poil.reproduce.refresh import rows_of
    from poil.reproduce.store import group_rows, read_store
    from poil.reproduce.work import group_id

    exp = get_experiment(experiment)
    found = [g for g in groups(exp.cells) if group_id(g) == gid]
    if not found:
        raise ValueError(
            f"--check {gid}: no group of {experiment} has that run directory name "
            f"(provenance.json's groups name theirs: expected one of "
            f"{sorted(group_id(g) for g in groups(exp.cells))[:6]} ...)"
        )
    (group,) = found
    stored = sorted(
        rows_of(group, read_store(store_path(results, experiment, scale))), key=_row_key
    )
    if not stored:
        raise ValueError(
            f"--check {gid}: {store_path(results, experiment, scale)} has no rows of it"
        )
    sc = SCALES[scale]
    dataset = ensure_data(
        group.cells[0], sc, experts_folder(experts), None if data_root is None else Path(data_root)
    )
    with tempfile.TemporaryDirectory(prefix="poil-check-") as tmp:
        run_dir = group_dir(Path(tmp), scale, group)
        run_group(group, sc, dataset, str(run_dir))
        again = sorted(group_rows(exp, scale, group, run_dir), key=_row_key)
    by_key = {_row_key(r): r for r in again}
    differ = [r for r in stored if by_key.get(_row_key(r), {}).get("value") != r["value"]]
    extra = "" if len(again) == len(stored) else f" (the rerun has {len(again)} rows)"
    out(f"{group.key}: {len(stored) - len(differ)} of {len(stored)} rows equal the store's{extra}")
    out(f"  {versions_against_store(store_dir(results, experiment, scale) / PROVENANCE_FILE, gid)}")
    for r in differ[:10]:
        got = by_key.get(_row_key(r), {}).get("value", "missing")
        where = f"{r['method']} seed {r['seed']} step {r['step']} {r['metric']}"
        out(f"  {where}: store {r['value']}, rerun {got}")
    for line in differences(stored, by_key):
        out(f"  {line}")
    return not differ and len(again) == len(stored)


def versions_against_store(provenance: Path, gid: str) -> str:
    """The packages whose versions differ between the group's record and this process."""
    prov = json.loads(provenance.read_text())
    entry = next(
        (e for e in prov.get("groups", {}).values() if Path(e.get("run_dir", "")).name == gid), {}
    )
    then = entry.get("versions") or prov.get("versions") or {}
    now = package_versions()
    moved = [f"{k} {then.get(k)} -> {v}" for k, v in now.items() if k in then and then[k] != v]
    # The processor's vector width changes XLA's and oneDNN's rounding (docs/reproducing.md);
    # stores made before it was recorded say nothing of it.
    isa = (entry.get("cpu") or prov.get("cpu") or {}).get("vector_isa")
    if isa is not None and isa != (here := cpu_description()["vector_isa"]):
        moved.append(f"vector ISA {isa} -> {here}")
    # Groups trained before it was recorded say nothing of the code's content.
    code = entry.get("poil_code")
    if code is not None and code != (ours := code_digest()):
        moved.append(f"poil code {code[:16]} -> {ours[:16]}")
    return "versions as stored" if not moved else "versions stored -> rerun: " + ", ".join(moved)


def differences(stored: list[dict], rerun: dict[tuple, dict]) -> list[str]:
    """By how much a rerun's rows differ from the stored ones, per metric: the largest absolute
    difference and where the rows first part (an equal start then a drift is rounding that
    compounds; a difference from the first step is another computation), and the metric's mean
    at the last step, stored and rerun."""
    lines = []
    for metric in dict.fromkeys(r["metric"] for r in stored):
        pairs = [
            (r, float(rerun[_row_key(r)]["value"]))
            for r in stored
            if r["metric"] == metric and _row_key(r) in rerun
        ]
        parted = [(r, v) for r, v in pairs if v != float(r["value"])]
        if not parted:
            continue
        worst = max(abs(v - float(r["value"])) for r, v in parted)
        first = min(int(r["step"]) for r, _ in parted)
        last = max(int(r["step"]) for r, _ in pairs)
        at_last = [(float(r["value"]), v) for r, v in pairs if int(r["step"]) == last]
        mean_stored = sum(a for a, _ in at_last) / len(at_last)
        mean_rerun = sum(b for _, b in at_last) / len(at_last)
        lines.append(
            f"{metric}: {len(parted)} of {len(pairs)} rows differ, from step {first}; largest "
            f"difference {worst:.6g}; mean at step {last}: store {mean_stored:.6g}, "
            f"rerun {mean_rerun:.6g}"
        )
    return lines


def _row_key(row: dict) -> tuple:
    return (row["method"], str(row["seed"]), str(row["hparams"]), int(row["step"]), row["metric"])
