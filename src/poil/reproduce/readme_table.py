"""The README's compact form of a rendered table (``poil readme-table``): ours as mean ± std,
the paper's mean in brackets, '—' where a cell has not run yet (with the paper's number beside
it).

    poil readme-table results/table1/full/table.csv
    poil readme-table results/table3/full/table.csv --columns " · gauss"  # these columns
    poil readme-table --refresh docs/REPORT.md

``--refresh`` rewrites, in a report, every table whose caption names this command and a store
(the caption's paragraph, a blank line, the table) and whose header is the command's own, with
the store's numbers now, and the caption's "N of M groups" with the store's count; tables with
renamed or chosen columns are left as they are (``tests/reproduce/test_report.py`` checks their
numbers).
"""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

from poil.io import atomic_write_text

MADE_BY = re.compile(r"poil\s+readme-table\s+(results/\S+?table\.csv)")
"""A caption's command, the store's table.csv its group (a caption may wrap inside it)."""


def table_lines(path: str, only: str = "") -> list[str]:
    """The table at ``path`` as markdown lines; ``only``: keep the columns whose name contains
    it."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    columns = [c for c in dict.fromkeys(r["column"] for r in rows) if only in c]
    keys = list(dict.fromkeys((r["task"], r["row"]) for r in rows))
    cell = {(r["task"], r["row"], r["column"]): r for r in rows}
    lines = ["| task / data | " + " | ".join(columns) + " |", "|---" * (len(columns) + 1) + "|"]
    for task, row in keys:
        out = []
        for c in columns:
            r = cell.get((task, row, c))
            if r is None:
                out.append("—")
                continue
            text = f"{float(r['mean']):.1f} ± {float(r['std']):.1f}" if r["mean"] else "—"
            if r.get("paper_mean"):
                text += f" ({float(r['paper_mean']):.1f})"
            out.append(text)
        label = f"{task} {row}" if row and row != task else task
        lines.append(f"| {label} | " + " | ".join(out) + " |")
    return lines


def report_tables(text: str) -> list[tuple[str, int, int]]:
    """(store's table.csv, start, end) in ``text`` of each table a caption names this command
    and a store for."""
    found = []
    for m in MADE_BY.finditer(text):
        start = text.find("\n|", m.end()) + 1
        if start == 0 or text[m.end() : start].count("\n\n") != 1:
            continue  # a mention in prose, not a caption
        end = text.find("\n\n", start)
        found.append((m.group(1), start, end if end != -1 else len(text)))
    return found


def refresh(report: Path, root: Path) -> list[str]:
    """Rewrite ``report``'s tables that are this command's output verbatim (see the module's
    docstring); returns what was done to each captioned table."""
    text, done = report.read_text(), []
    for path, start, end in reversed(report_tables(text)):
        lines = table_lines(str(root / path))
        if text[start:end].splitlines()[0] != lines[0]:
            done.append(f"{path}: kept (its columns are the report's own)")
            continue
        text = text[:start] + "\n".join(lines) + text[end:]
        prov = json.loads((root / path).with_name("provenance.json").read_text())
        caption = text.rfind(path, 0, start)
        head = text[caption:start]
        head = re.sub(
            r"`, \d+ of (\d+) groups\)", f"`, {len(prov['groups'])} of \\1 groups)", head, count=1
        )
        text = text[:caption] + head + text[start:]
        done.append(f"{path}: refreshed ({len(lines) - 2} rows)")
    atomic_write_text(report, text)  # a stop mid-write leaves the old report whole
    return done[::-1]
