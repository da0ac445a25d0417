"""``poil reproduce``: run an experiment's groups, resumably, and keep a tidy results store.

Layout: the work directory (default ``runs/reproduce``) holds one ``poil train`` run directory
per group, ``<work>/<scale>/<hash of the group's key and grid>``: a group two experiments share
(Table 1's BC runs are also the Gaussian-head BC of ``table1_heads``) trains once, and once its
run directory is gone the other experiment takes its rows from the first one's store. The results
directory (default ``results``) holds ``<experiment>/<scale>/results.csv`` (tidy rows, rebuilt
from the finished run directories after every group, so a kill at any moment loses only the
unfinished group's last chunk and never duplicates a row) and ``provenance.json``. Data is
collected once with ``poil collect`` into the Minari root and reused.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from poil.data.collect import collect, is_complete, recorded_expert_sha256
from poil.data.loaders import minari_root
from poil.devices import available_cores, claim_cores, configure_cpu
from poil.io import atomic_write_text, try_lock
from poil.provenance import provenance
from poil.reproduce.experiments import (
    SCALES,
    Cell,
    Experiment,
    Group,
    Scale,
    get_experiment,
    groups,
)
from poil.reproduce.storage import StorageSpec
from poil.reproduce.store import (
    STORE_FILE,
    cell_for,
    group_rows,
    read_store,
    store_dir,
    store_path,
    write_store,
)
from poil.tasks import get_task
from poil.train.run import TrainConfig, train
from poil.train.run_dir import RunDir, RunLockedError


def group_id(group: Group) -> str:
    """A hash of the group's key and grid: the same for every experiment with this group."""
    identity = json.dumps([group.key, sorted(group.grid.items())], ensure_ascii=True)
    return hashlib.sha256(identity.encode()).hexdigest()[:12]


def group_dir(work: Path, scale: str, group: Group) -> Path:
    """The group's run directory: the same for every experiment with this group."""
    return Path(work) / scale / group_id(group)


def _episodes(cell: Cell, scale: Scale) -> int:
    if scale.max_demos is None:
        return cell.data.episodes
    return min(cell.data.episodes, scale.max_demos)


def scaled_dataset_id(cell: Cell, scale: Scale) -> str:
    """The Minari id of the cell's dataset at ``scale`` (fewer episodes where it caps them)."""
    spec = cell.data
    return spec.dataset_id.replace(f"-{spec.episodes}ep-", f"-{_episodes(cell, scale)}ep-")


def data_lock_path(dataset_dir: Path) -> Path:
    """The lock a process holds while it collects ``dataset_dir``."""
    name = hashlib.sha256(str(Path(dataset_dir).resolve()).encode()).hexdigest()[:16]
    return Path(tempfile.gettempdir()) / f"poil-data-{name}.lock"


def ensure_data(
    cell: Cell, scale: Scale, experts: Path, data_root: Path | None, wait: bool = True
) -> str | None:
    """The cell's dataset directory, collected from ``experts`` the first time; None, with
    ``wait`` False, when another process is collecting it."""
    episodes = _episodes(cell, scale)
    spec = cell.data
    dataset_id = scaled_dataset_id(cell, scale)
    root = minari_root(None if data_root is None else str(data_root))
    target = root / dataset_id
    # Two processes of one queue (one per core) must not collect the same dataset at once.
    lock = try_lock(data_lock_path(target), wait=wait)
    if lock is None:
        return None
    try:
        if not collected(target, episodes):
            if target.exists():  # a collection a kill cut off: its cleanup never ran
                shutil.rmtree(target)
            _collect(cell, episodes, experts, root, dataset_id)
        else:
            check_expert(target, Path(experts) / spec.expert)
    finally:
        lock.close()
    return str(target)


def check_expert(target: Path, expert: Path) -> None:
    """A dataset collected before is used only if the expert file behind it is the same one
    (by content: the sha256 the collection recorded)."""
    from poil.data.dataset import DataError

    recorded = recorded_expert_sha256(target)
    if expert.is_file():
        found = hashlib.sha256(expert.read_bytes()).hexdigest()
        if found != recorded:
            raise DataError(
                f"{expert}: expert file changed since {target} was collected from it (sha256 "
                f"{found[:16]}..., the dataset recorded {str(recorded)[:16]}"
                "...); delete the dataset to collect it again, or put the original expert back"
            )


def collect_all(
    cells: list[Cell], scale: Scale, experts: Path, data_root: Path | None
) -> list[str]:
    """Each cell's dataset directory (see ``ensure_data``). Datasets another process is
    collecting are passed over and waited for last, so that processes of one queue collect
    different datasets at once instead of queueing behind each other."""
    found: list[str | None] = [ensure_data(c, scale, experts, data_root, wait=False) for c in cells]
    return [
        d if d is not None else str(ensure_data(c, scale, experts, data_root))
        for c, d in zip(cells, found, strict=True)
    ]


def collected(target: Path, episodes: int) -> bool:
    """Whether ``target`` holds a whole ``poil collect`` dataset of ``episodes`` episodes."""
    return is_complete(target, episodes)


def _collect(cell: Cell, episodes: int, experts: Path, root: Path, dataset_id: str) -> None:
    """Roll the cell's expert out into ``root / dataset_id``."""
    spec = cell.data
    expert = Path(experts) / spec.expert
    if not expert.is_file():
        raise FileNotFoundError(
            f"{expert}: expert file for {cell.task} not found (pass --experts DIR, the "
            "folder of ../shared/experts)"
        )
    collect(
        str(expert),
        spec.task,
        episodes=episodes,
        actions=spec.actions,
        seed=spec.seed,
        dataset_id=dataset_id,
        root=str(root),
        workers=available_cores(),  # episode i's seeds do not depend on the split
        progress=False,
    )


def train_config(group: Group, scale: Scale, dataset: str) -> TrainConfig:
    cell = group.cells[0]
    demos = cell.demos
    if demos is not None and scale.max_demos is not None:
        demos = min(demos, scale.max_demos)
    return TrainConfig(
        algo=cell.algo,
        task=cell.task,
        dataset=dataset,
        traj=cell.traj,
        demos=demos,
        steps=scale.steps,
        seeds=scale.seeds,
        eval_every=scale.eval_every,
        eval_dense_every=scale.eval_dense_every,
        eval_dense_window=scale.eval_dense_window,
        eval_episodes=scale.eval_episodes,
        head=cell.head,
        **{k: tuple(v) for k, v in group.grid.items()},
        **dict(cell.options),
    )


def run_group(
    group: Group,
    scale: Scale,
    dataset: str,
    run_dir: str,
    cpu_devices: int | None = None,
    pin: bool = False,
    on_checkpoint: Callable[[], None] | None = None,
) -> float:
    """Train one group to the end (resuming it if it was interrupted); returns the wall time.
    The unit of work of both executors. ``cpu_devices``: set JAX's CPU device count first (a
    fresh Ray worker), so that members split as they would in the driver; ``pin``: first pin
    the process to that many free cores (``poil.devices.claim_cores``); ``on_checkpoint``:
    see ``poil.train.run.train``."""
    if pin and cpu_devices is not None:
        claim_cores(cpu_devices)
    if cpu_devices is not None:
        configure_cpu(cpu_devices)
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
    for asked, known, what in (
        (tasks, {c.task for g in todo for c in g.cells}, "task"),
        (methods, {c.method for g in todo for c in g.cells}, "method"),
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
    todo: list[Group], dirs: list[str], sc: Scale, experts: Path, root: Path | None,
    finished: Callable[[int, float], None], progress: bool,
    fits: Callable[[Group], str | None] | None = None,
    resumable: bool = False,
) -> None:  # fmt: skip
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
                print(f"after the groups that fit: {todo[i].key} ({why}; it resumes in a "
                      "later run from its checkpoint)", flush=True)  # fmt: skip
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
    experts: str | Path = "../shared/experts",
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
) -> Path:
    """Run every group of ``experiment`` at ``scale`` (finished groups are skipped, interrupted
    ones resume); returns the results store's path. ``render_each``: rewrite the table and the
    plots with the store after every group, so that results/ stays consistent mid-run.

    ``executor="ray"``: each group is a Ray task on the cluster at ``address`` (None: a local
    instance, or the one already initialised), with ``task_cpus`` CPUs and as many JAX CPU
    devices per task (the device count changes rounding in the last float bits, so the local
    executor's numbers are matched by ``task_cpus`` equal to its device count). The nodes need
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
        _run_local(todo, dirs, sc, Path(experts), root, finished, progress, fits, resumable)
    else:
        from poil.reproduce.cluster import run_on_cluster

        run_on_cluster(
            todo, dirs, sc, Path(experts), root, finished, task_cpus, pin, opened, task_gpus
        )
    return store_path(results, experiment, scale)


WORK_ROLE, DATA_ROLE = "<work>", "<data-root>"
"""How provenance names the work directory and the Minari root when they are not inside the
repository: by their role, never by a machine's absolute path."""


def portable_path(path: str) -> str:
    """``path`` as provenance records it: relative to the repository if inside it; a run
    directory (``.../<scale>/<group id>``) under ``<work>``; a collected dataset under
    ``<data-root>``; anything else as given."""
    p = Path(path)
    if not p.is_absolute():
        return path
    try:
        return str(p.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        pass
    parts = p.parts
    if "poil-reproduce" in parts:
        return str(Path(DATA_ROLE, *parts[parts.index("poil-reproduce") :]))
    if len(parts) >= 3 and parts[-2] in SCALES:
        return str(Path(WORK_ROLE, *parts[-2:]))
    return path


EXPERTS_ROLE = "EXPERTS_DIR"
"""How a command names its experts directory: the reader's own (docs/experts.md), wherever the
run's was."""


def portable_command(command: str) -> str:
    """A command anyone can rerun: ``--work`` and ``--data-root`` given as absolute paths are
    dropped (the defaults, or the reader's own), ``--experts`` is named by its role, other
    absolute paths made portable."""
    import shlex

    words, out, i = shlex.split(command), [], 0
    while i < len(words):
        w = words[i]
        if (
            w in ("--work", "--data-root")
            and i + 1 < len(words)
            and Path(words[i + 1]).is_absolute()
        ):
            i += 2
            continue
        if w == "--experts" and i + 1 < len(words):
            out += [w, EXPERTS_ROLE]
            i += 2
            continue
        out.append(portable_path(w) if w.startswith("/") else w)
        i += 1
    return " ".join(shlex.quote(w) for w in out)


def portable_provenance(prov: dict[str, Any]) -> dict[str, Any]:
    """``prov`` with its commands, run directories and datasets made portable (above)."""
    commands = []
    for c in prov.get("commands", []):
        if (c := portable_command(c)) not in commands:
            commands.append(c)
    prov["commands"] = commands
    for entry in prov.get("groups", {}).values():
        for key in ("run_dir", "dataset"):
            if isinstance(entry.get(key), str):
                entry[key] = portable_path(entry[key])
    return prov


def scale_settings(scale: str) -> dict[str, Any]:
    """The scale's settings as provenance.json stores them (JSON types), to compare with it."""
    return json.loads(json.dumps(vars(SCALES[scale])))


def _current_entry(entry: dict[str, Any], group: Group) -> dict[str, Any]:
    """A kept provenance entry in today's form: older code recorded only the reference
    scores' source (a string), today's records hold the task's min, max and source."""
    if isinstance(entry.get("reference_scores"), str):
        return {**entry, "reference_scores": get_task(group.cells[0].task).reference_scores}
    return entry


def refresh_results(
    exp: Experiment, scale: str, work: Path, out: Path, command: str | None = None
) -> set[str]:
    """Write ``out/results.csv`` and ``out/provenance.json`` from the run directories of
    ``exp``'s finished groups (the caller serialises concurrent writers); returns the keys of
    the groups the store holds. A group the store already holds whose run directory is gone
    (a work directory deleted, or results/ carried to a fresh machine) keeps its rows and its
    provenance, as long as the scale's settings are those it was trained with. The top-level
    ``poil_commit`` is the code that wrote the store; each group records the code that trained
    it."""
    prov_path = out / "provenance.json"
    prov: dict[str, Any] = json.loads(prov_path.read_text()) if prov_path.exists() else {}
    settings = scale_settings(scale)
    same_settings = prov.get("scale_settings") == settings
    old_entries: dict[str, Any] = prov.get("groups", {}) if same_settings else {}
    csv_path = out / STORE_FILE
    old_rows = read_store(csv_path) if old_entries and csv_path.exists() else []
    prov.update(experiment=exp.name, scale=scale)
    prov.update(
        provenance(), section=exp.section, title=exp.title, scale_settings=vars(SCALES[scale])
    )
    prov["missing_methods"] = exp.missing_methods
    prov.setdefault("commands", [])
    if command and command not in prov["commands"]:
        prov["commands"].append(command)
    rows: list[dict[str, Any]] = []
    entries: dict[str, Any] = {}
    for group in groups(exp.cells):
        run_dir = group_dir(work, scale, group)
        finished_rows = group_rows(exp, scale, group, run_dir)
        if not finished_rows:
            # The same group only: its run directory's name hashes its key and its grid.
            kept = rows_of(group, old_rows) if holds(old_entries.get(group.key), run_dir) else []
            if kept:
                rows.extend(kept)
                entries[group.key] = _current_entry(old_entries[group.key], group)
            elif borrowed := borrowed_rows(exp, scale, group, run_dir, out.parent.parent):
                rows.extend(borrowed[0])
                entries[group.key] = _current_entry(borrowed[1], group)
            continue
        rows.extend(finished_rows)
        run = RunDir(run_dir)
        record = run.record()
        wall = run.wall_seconds()
        prepare_s = run.prepare_seconds()
        task = get_task(group.cells[0].task)
        entries[group.key] = {
            "run_dir": str(run_dir),
            "wall_s": None if wall is None else round(wall, 1),
            **({} if prepare_s is None else {"prepare_s": round(prepare_s, 1)}),
            "cpu_cores": run.read_summary().get("cpu_cores", 1),
            "env_id": task.env_id,
            "reference_scores": task.reference_scores,
            "dataset": record["config"]["dataset"],
            "poil_commit": record.get("poil_commit"),  # the code that trained it
        }
    prov["groups"] = entries
    write_store(csv_path, rows)
    atomic_write_text(prov_path, json.dumps(portable_provenance(prov), indent=2))
    return set(entries)


def refresh_store(
    experiment: str,
    scale: str,
    work: str | Path = "runs/reproduce",
    results: str | Path = "results",
    command: str | None = None,
    *,
    render: bool = False,
) -> set[str]:
    """:func:`refresh_results` under the store's lock (``poil reproduce`` after each group, and
    ``poil table --refresh`` without training): the store then holds exactly the experiment's
    finished groups, and drops rows of cells the experiment no longer has (after a change of
    ``CHOSEN_READING``). ``render``: rewrite the table and the plots too, under the same lock.
    Returns the keys of the groups the store holds."""
    exp = get_experiment(experiment)
    out = store_dir(results, experiment, scale)
    out.mkdir(parents=True, exist_ok=True)
    lock = try_lock(out / ".lock", wait=True)
    try:
        stored = refresh_results(exp, scale, Path(work), out, command)
        if render:
            from poil.reproduce.plot import write_plots
            from poil.reproduce.render import write_table

            write_table(experiment, scale, results)
            write_plots(experiment, scale, results)
    finally:
        lock.close()
    return stored


def stored_groups(results: str | Path, scale: str) -> dict[str, dict[str, Any]]:
    """Every store's groups at ``scale`` trained under this scale's settings: experiment ->
    group key -> provenance entry."""
    settings = scale_settings(scale)
    out = {}
    for prov_path in sorted(Path(results).glob(f"*/{scale}/provenance.json")):
        prov = json.loads(prov_path.read_text())
        if prov.get("scale_settings") == settings:
            out[prov_path.parent.parent.name] = prov.get("groups", {})
    return out


def holds(entry: dict[str, Any] | None, run_dir: Path) -> bool:
    """A provenance entry stands for the group of ``run_dir``: the same key with another grid
    trains in another run directory, whose name hashes both."""
    return entry is not None and Path(entry.get("run_dir", "")).name == run_dir.name


def borrowed_rows(
    exp: Experiment, scale: str, group: Group, run_dir: Path, results: Path
) -> tuple[list[dict[str, Any]], dict[str, Any]] | None:
    """The rows and provenance entry another experiment's store holds for ``group`` (the same
    run directory name, trained with the same scale settings), relabelled as ``exp``'s cells:
    Table 1's Gaussian-head runs stand in ``table1_heads`` too after their run directories are
    gone. None if no store under ``results`` has the group."""
    for other_name, stored in stored_groups(results, scale).items():
        entry = stored.get(group.key)
        if other_name == exp.name or not holds(entry, run_dir):
            continue
        try:
            other = get_experiment(other_name)
        except ValueError:  # a store of an experiment this version no longer has
            continue
        twin = next((g for g in groups(other.cells) if g.key == group.key), None)
        if twin is None:
            continue
        rows = []
        for row in rows_of(twin, read_store(store_path(results, other_name, scale))):
            cell = cell_for(group, json.loads(row["hparams"]))
            if cell is not None:
                rows.append({**row, "experiment": exp.name, "method": cell.method})
        if rows:
            return rows, {**entry, "adopted_from": f"{other_name}/{scale}"}
    return None


def rows_of(group: Group, rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The store rows that belong to ``group``'s cells."""
    cells = {(c.method, c.task, c.data.dataset_id, c.selection) for c in group.cells}
    return [r for r in rows if (r["method"], r["task"], r["dataset"], r["selection"]) in cells]
