"""The index of results/README.md (``poil index``): one row per store
(results/EXPERIMENT/SCALE/) with its groups done, a link to its table and the core-hours its
groups' timing records sum to.

Only the text between the two marker lines is replaced (the hand-written part above stays);
the file is written atomically, so a reader never sees half of it.
"""

from __future__ import annotations

import csv
import json
import os
import re
import tempfile
from pathlib import Path

from poil.reproduce.experiments import EXPERIMENTS
from poil.reproduce.status import experiment_status
from poil.reproduce.store import STORE_FILE

BEGIN = "<!-- index: made by poil index, do not edit by hand -->"
END = "<!-- end of index -->"
ANY_BEGIN = re.compile(r"<!-- index: made by [^>]*, do not edit by hand -->")
"""The opening marker whatever tool it names, so an index written before ``poil index``
(by scripts/results_index.py) is replaced, not kept beside a second one."""


def store_row(store: Path, work: str) -> str:
    """The index row of one store: experiment, scale, title, methods, groups, table, hours."""
    experiment, scale = store.parent.name, store.name
    prov = json.loads((store / "provenance.json").read_text())
    groups = prov.get("groups", {}).values()
    core_s = sum(g["wall_s"] * g.get("cpu_cores", 1) for g in groups if g.get("wall_s"))
    with open(store / STORE_FILE, newline="") as f:
        methods = {r["method"] for r in csv.DictReader(f)}
    statuses = experiment_status(experiment, scale, work=work, results=store.parent.parent)
    done = sum(s.state == "done" for s in statuses)
    complete = "yes" if done == len(statuses) else "no"
    table = f"[table]({experiment}/{scale}/table.md)"
    return (
        f"| {experiment} | {scale} | {prov.get('title', '')} | {len(methods)} | "
        f"{done} / {len(statuses)} | {complete} | {table} | {core_s / 3600:.2f} |"
    )


def index(results: Path, work: str) -> str:
    """The text between the markers: the table of stores, then the experiments with none."""
    stores = sorted(
        p.parent
        for p in results.glob("*/*/provenance.json")
        if p.parent.parent.name in EXPERIMENTS and (p.parent / STORE_FILE).exists()
    )
    lines = [
        "| experiment | scale | what | methods | groups done | complete? | table | core-hours |",
        "|---|---|---|---|---|---|---|---|",
        *(store_row(s, work) for s in stores),
    ]
    none = sorted(set(EXPERIMENTS) - {s.parent.name for s in stores})
    if none:
        lines += ["", "No store yet: " + ", ".join(f"`{n}`" for n in none) + "."]
    return "\n".join(lines)


def write_index(results: Path, work: str) -> None:
    """Replace the index in ``results/README.md`` (append it when the markers are missing)."""
    path = results / "README.md"
    text = path.read_text() if path.exists() else "# Results\n"
    begin = ANY_BEGIN.search(text)
    head, rest = (text[: begin.start()], text[begin.end() :]) if begin else (text, "")
    tail = rest.partition(END)[2] if rest else "\n"
    new = f"{head.rstrip()}\n\n{BEGIN}\n{index(results, work)}\n{END}{tail}"
    fd, tmp = tempfile.mkstemp(dir=results, prefix=".README.md.")
    with os.fdopen(fd, "w") as f:
        f.write(new)
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)
