"""docs/REPORT.md's tables hold the stores' numbers: every table whose caption names
``scripts/readme_table.py STORE/table.csv`` has, in each row and each column the script prints,
that very cell (a dash or a number); a column of its own naming holds, in each row, only
numbers the script prints for that store's row (columns may be left out, numbers may not
differ)."""

import importlib.util
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REPORT = ROOT / "docs" / "REPORT.md"


def _readme_table():
    spec = importlib.util.spec_from_file_location(
        "readme_table", ROOT / "scripts" / "readme_table.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _cells(line: str) -> list[str]:
    return [c.strip().replace("−", "-") for c in line.strip().strip("|").split("|")]


def _rows(lines: list[str]) -> dict[str, list[str]]:
    """Row label -> its cells, for a markdown table's body (header and rule left out)."""
    return {cells[0]: cells[1:] for cells in map(_cells, lines[2:])}


def report_tables(text: str) -> list[tuple[str, list[str]]]:
    """(store's table.csv, the table's lines) of each captioned table (readme_table's rule)."""
    return [(path, text[a:b].splitlines()) for path, a, b in _readme_table().report_tables(text)]


def mismatches(text: str) -> tuple[int, list[str]]:
    """How many captioned tables ``text`` has, and each cell or row the stores do not have."""
    script = _readme_table()
    tables = report_tables(text)
    bad = []
    for path, lines in tables:
        store = script.table_lines(str(ROOT / path))
        ours, columns = _rows(store), _cells(store[0])[1:]
        header = _cells(lines[0])[1:]
        for label, cells in _rows(lines).items():
            if label not in ours:
                bad.append(f"{path}: row {label!r} is not in the store")
                continue
            for name, c in zip(header, cells, strict=False):
                if name in columns:  # a column the store has: its very cell, "—" included
                    if c != ours[label][columns.index(name)]:
                        bad.append(f"{path}: {label}: {name}: {c} is not the store's")
                elif "±" in c and c not in ours[label]:  # a renamed column: one of the row's
                    bad.append(f"{path}: {label}: {c} is not the store's")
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
    # The mean moved by 0.1, whatever its sign or its bold/underline markup.
    mean = re.search(r"-?\d+\.\d", cell)
    assert mean is not None, cell
    other = cell[: mean.start()] + f"{float(mean[0]) + 0.1:.1f}" + cell[mean.end() :]
    column = _cells(lines[0])[1:][cells.index(cell)]
    assert mismatches(text.replace(row, row.replace(cell, other, 1), 1))[1] == [
        f"{path}: {label}: {column}: {other} is not the store's"
    ]
    # Two cells swapped, and a dash for a number, are caught too.
    second = next(c for c in cells if "±" in c and c != cell)
    swapped = row.replace(cell, "\0", 1).replace(second, cell, 1).replace("\0", second, 1)
    assert len(mismatches(text.replace(row, swapped, 1))[1]) == 2
    dashed = row.replace(cell, "—", 1)
    assert mismatches(text.replace(row, dashed, 1))[1] == [
        f"{path}: {label}: {column}: — is not the store's"
    ]
    renamed = row.replace(label, f"{label} renamed", 1)
    assert mismatches(text.replace(row, renamed, 1))[1] == [
        f"{path}: row '{label} renamed' is not in the store"
    ]


def test_refresh_rewrites_the_verbatim_tables_and_their_group_count(tmp_path):
    """A report whose verbatim table is stale (one number, the group count) gets the store's
    numbers back; a table with its own columns is left as it is."""
    script = _readme_table()
    fresh = "\n".join(script.table_lines(str(ROOT / "results/table4_reading/full/table.csv")))
    renamed = "| task | POIL |\n|---|---|\n| door demos100 | 1.0 ± 0.0 |"
    stale_row = fresh.splitlines()[2]
    cell = next(c.strip() for c in stale_row.strip("|").split("|")[1:] if "±" in c)
    stale = fresh.replace(cell, "0.0 ± 0.0", 1)
    report = tmp_path / "REPORT.md"
    report.write_text(
        "Intro.\n\n(`python scripts/readme_table.py results/table4_reading/full/table.csv`, "
        f"3 of 36 groups):\n\n{stale}\n\nProse.\n\n(`python scripts/readme_table.py "
        f"results/table2/full/table.csv`):\n\n{renamed}\n"
    )
    done = script.refresh(report, ROOT)
    assert done == [
        "results/table4_reading/full/table.csv: refreshed (12 rows)",
        "results/table2/full/table.csv: kept (its columns are the report's own)",
    ]
    text = report.read_text()
    assert fresh in text and "0.0 ± 0.0" not in text and renamed in text
    assert "`, 36 of 36 groups):" in text
