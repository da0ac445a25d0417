"""docs/REPORT.md's tables hold the stores' numbers: every table whose caption names
``scripts/readme_table.py STORE/table.csv`` has, in each row, only cells that the script prints
for that store's row (columns may be renamed or left out, numbers may not differ)."""

import importlib.util
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REPORT = ROOT / "docs" / "REPORT.md"
MADE_BY = re.compile(r"scripts/readme_table\.py\s+(results/\S+?table\.csv)")


def _readme_table():
    spec = importlib.util.spec_from_file_location(
        "readme_table", ROOT / "scripts" / "readme_table.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _rows(lines: list[str]) -> dict[str, list[str]]:
    """Row label -> its cells, for a markdown table's body (header and rule left out)."""
    out = {}
    for line in lines[2:]:
        cells = [c.strip().replace("−", "-") for c in line.strip().strip("|").split("|")]
        out[cells[0]] = cells[1:]
    return out


def report_tables(text: str) -> list[tuple[str, list[str]]]:
    """(store's table.csv, the table's lines) for each caption that names the script and runs
    straight into its table (the caption's paragraph, a blank line, the table)."""
    found = []
    for m in MADE_BY.finditer(text):
        start = text.find("\n|", m.end()) + 1
        if start == 0 or text[m.end() : start].count("\n\n") != 1:
            continue  # a mention in prose, not a caption
        end = text.find("\n\n", start)
        found.append((m.group(1), text[start : end if end != -1 else None].splitlines()))
    return found


def mismatches(text: str) -> tuple[int, list[str]]:
    """How many captioned tables ``text`` has, and each cell or row the stores do not have."""
    script = _readme_table()
    tables = report_tables(text)
    bad = []
    for path, lines in tables:
        ours = _rows(script.table_lines(str(ROOT / path)))
        for label, cells in _rows(lines).items():
            if label not in ours:
                bad.append(f"{path}: row {label!r} is not in the store")
                continue
            bad += [f"{path}: {label}: {c} is not the store's" for c in cells
                    if "±" in c and c not in ours[label]]  # fmt: skip
    return len(tables), bad


def test_every_captioned_report_table_holds_its_stores_numbers():
    checked, bad = mismatches(REPORT.read_text())
    assert checked >= 8  # Tables 1-4 and their readings: the check is not vacuous
    assert bad == []


def test_the_check_catches_a_number_or_a_row_that_differs():
    text = REPORT.read_text()
    path, lines = report_tables(text)[0]
    row = lines[2]
    label, *cells = (c.strip() for c in row.strip("|").split("|"))
    cell = next(c for c in cells if "±" in c)
    mean = cell.split(" ± ")[0]
    other = cell.replace(mean, f"{float(mean) + 0.1:.1f}", 1)
    assert mismatches(text.replace(row, row.replace(cell, other, 1), 1))[1] == [
        f"{path}: {label}: {other} is not the store's"
    ]
    renamed = row.replace(label, f"{label} renamed", 1)
    assert mismatches(text.replace(row, renamed, 1))[1] == [
        f"{path}: row '{label} renamed' is not in the store"
    ]
