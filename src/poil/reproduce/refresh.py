"""A results store rebuilt from the finished run directories (after every group, so a kill
at any moment loses only the unfinished group's last chunk and never duplicates a row), or
borrowed from the store of an experiment that shares the group."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from poil.devices import CpuLayout, recorded_layout
from poil.envs.tasks import get_task
from poil.io import atomic_write_text, try_lock
from poil.provenance import provenance
from poil.reproduce.experiments import (
    SCALES,
    Experiment,
    Group,
    get_experiment,
    groups,
)
from poil.reproduce.portable import portable_provenance
from poil.reproduce.store import (
    STORE_FILE,
    cell_for,
    group_rows,
    read_store,
    store_dir,
    store_path,
    write_store,
)
from poil.reproduce.work import group_dir
from poil.training.run_dir import RunDir
from poil.validation import ConfigError

PROVENANCE_FILE = "provenance.json"


def scale_settings(scale: str) -> dict[str, Any]:
    """The scale's settings as provenance.json stores them (JSON types), to compare with it."""
    return json.loads(json.dumps(vars(SCALES[scale])))


def _current_entry(entry: dict[str, Any], group: Group) -> dict[str, Any]:
    """A kept provenance entry in today's form: older code recorded only the reference
    scores' source (a string), today's records hold the task's min, max and source."""
    if isinstance(entry.get("reference_scores"), str):
        entry = {**entry, "reference_scores": get_task(group.cells[0].task).reference_scores}
    if "layout" not in entry and (layout := recorded_layout(entry)) is not None:
        entry = {**entry, "layout": layout.to_json()}
    return entry


def common_layout(entries: dict[str, Any], where: Path) -> CpuLayout | None:
    """The one layout ``entries`` (a store's groups) were trained with; a store that mixes
    layouts is refused (its numbers would not be one experiment's)."""
    layouts = {recorded_layout(e) for e in entries.values()} - {None}
    if len(layouts) > 1:
        raise ConfigError(
            f"{where}: groups: trained with {len(layouts)} layouts ("
            + "; ".join(sorted(x.describe() for x in layouts))
            + "), expected one"
        )
    return next(iter(layouts), None)


def store_layout(results: str | Path, experiment: str, scale: str) -> CpuLayout | None:
    """The layout a store's groups were trained with (None: no store yet, or none recorded)."""
    path = store_dir(results, experiment, scale) / PROVENANCE_FILE
    if not path.exists():
        return None
    return common_layout(json.loads(path.read_text()).get("groups", {}), path)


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
    prov_path = out / PROVENANCE_FILE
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
        summary = run.read_summary()
        wall = run.wall_seconds()
        prepare_s = run.prepare_seconds()
        layout = recorded_layout(summary)
        task = get_task(group.cells[0].task)
        entries[group.key] = {
            "run_dir": str(run_dir),
            "wall_s": None if wall is None else round(wall, 1),
            **({} if prepare_s is None else {"prepare_s": round(prepare_s, 1)}),
            "cpu_cores": summary.get("cpu_cores", 1),
            **({} if layout is None else {"layout": layout.to_json()}),
            "env_id": task.env_id,
            "reference_scores": task.reference_scores,
            "dataset": record["config"]["dataset"],
            "poil_commit": record.get("poil_commit"),  # the code that trained it
            **({"poil_code": record["poil_code"]} if record.get("poil_code") else {}),
        }
    prov["groups"] = entries
    # "Made with": the commands that trained some of the store's groups, not every pass over
    # it (a rerun with nothing left to do adds nothing).
    if command and set(entries) - set(old_entries) and command not in prov["commands"]:
        prov["commands"].append(command)
    layout = common_layout(entries, prov_path)  # the groups', not the refreshing process's
    prov["layout"] = None if layout is None else layout.to_json()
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
