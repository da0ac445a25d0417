"""docs/REPORT.md's tables hold the stores' numbers: every table whose caption names
``poil readme-table STORE/table.csv`` has, in each row and each column the command prints,
that very cell (a dash or a number); a column of its own naming holds, in each row, only
numbers the command prints for that store's row (columns may be left out, numbers may not
differ). Every other table with "mean ± std" cells has each such number in the store its
caption names (any store where it names none), in a row of that task whose row key its row
names, and in the same column where the column's name is the store's; a table of numbers no
store holds says so in its caption (``NOT_A_STORE``)."""

import csv
import re

import pytest

from poil.cli import main
from poil.reproduce import readme_table
from tests import ROOT

REPORT = ROOT / "docs" / "REPORT.md"
MEAN_STD = re.compile(r"(-?\d+\.\d) ± (\d+\.\d)")
STORE = re.compile(r"results/\w+/(?:full|reduced)")
NOT_A_STORE = "<!-- numbers made by the commands below, not a store's -->"


def _cells(line: str) -> list[str]:
    return [c.strip().replace("−", "-") for c in line.strip().strip("|").split("|")]


def _rows(lines: list[str]) -> dict[str, list[str]]:
    """Row label -> its cells, for a markdown table's body (header and rule left out)."""
    return {cells[0]: cells[1:] for cells in map(_cells, lines[2:])}


def report_tables(text: str) -> list[tuple[str, list[str]]]:
    """(store's table.csv, the table's lines) of each captioned table (readme_table's rule)."""
    return [(path, text[a:b].splitlines()) for path, a, b in readme_table.report_tables(text)]


def mismatches(text: str) -> tuple[int, list[str]]:
    """How many captioned tables ``text`` has, and each cell or row the stores do not have."""
    tables = report_tables(text)
    bad = []
    for path, lines in tables:
        store = readme_table.table_lines(str(ROOT / path))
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


def _store_cells(store: str) -> list[tuple[str, str, str, str]]:
    """(task, row, column, "mean ± std" as readme_table prints it) of each cell run."""
    with open(ROOT / store / "table.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["mean"]]
    return [
        (r["task"], r["row"], r["column"], f"{float(r['mean']):.1f} ± {float(r['std']):.1f}")
        for r in rows
    ]


def _names_row(label: str, others: list[str], row: str) -> bool:
    """Whether a table row names the store's row key ("traj1/R0", "demos100"): its first part
    in the label ("hopper traj 1"), whole or by its number ("door 100"); each other part (a
    reading) one of the row's other cells, or in the label."""
    flat = label.lower().replace(" ", "")
    first, *rest = row.lower().split("/")
    number = re.sub(r"\D", "", first)
    named = first in flat or bool(number and re.search(rf"\b{number}\b", label))
    return (not first or named) and all(
        part in flat or part in {c.lower() for c in others} for part in rest
    )


def loose_mismatches(text: str) -> tuple[int, list[str]]:
    """How many uncaptioned "mean ± std" tables ``text`` has that a store holds, and each of
    their numbers the store does not have where the table puts it."""
    text = text.replace("−", "-")
    blocks = text.split("\n\n")
    every = sorted(str(p.parent.relative_to(ROOT)) for p in ROOT.glob("results/*/*/table.csv"))
    checked, bad = 0, []
    for caption, block in zip(blocks, blocks[1:], strict=False):
        lines = block.strip("\n").splitlines()
        if not lines or not all(line.startswith("|") for line in lines):
            continue
        if readme_table.MADE_BY.search(caption) or NOT_A_STORE in caption:
            continue
        if not MEAN_STD.search(block):
            continue
        checked += 1
        stores = STORE.findall(caption) or every
        cells = [c for store in stores for c in _store_cells(store)]
        tasks, columns = {c[0] for c in cells}, {c[2] for c in cells}
        header = _cells(lines[0])[1:]
        for line in lines[2:]:
            label, *row = _cells(line)
            task = re.split(r"[\s,]", label)[0]
            others = [c for c in row if not MEAN_STD.search(c)]
            for name, cell in zip(header, row, strict=False):
                for m in MEAN_STD.finditer(cell):
                    number = f"{m[1]} ± {m[2]}"
                    if not any(
                        n == number
                        and (task not in tasks or t == task)
                        and (name not in columns or c == name)
                        and (t != task or _names_row(label, others, r))
                        for t, r, c, n in cells
                    ):
                        where = ", ".join(stores) if len(stores) < 3 else "any store"
                        bad.append(f"{label[:60]}: {name}: {number} is not in {where}")
    return checked, bad


def test_every_captioned_report_table_holds_its_stores_numbers():
    checked, bad = mismatches(REPORT.read_text())
    assert checked >= 8  # Tables 1-4 and their readings: the check is not vacuous
    assert bad == []


def test_every_other_mean_std_table_holds_its_stores_numbers():
    checked, bad = loose_mismatches(REPORT.read_text())
    assert checked >= 5  # the claims, readings, Table 3 negative, Tables 2 and 4 reduced ones
    assert bad == []


def test_the_loose_check_catches_a_swap_a_wrong_row_and_a_changed_number():
    text = REPORT.read_text()
    readings = next(line for line in text.splitlines() if line.startswith("| hopper traj 1 | H1 |"))
    r0 = next(line for line in text.splitlines() if line.startswith("| hopper traj 1 | R0 |"))
    bc, poil = _cells(readings)[2], _cells(readings)[4]
    swapped = readings.replace(bc, "\0").replace(poil, bc).replace("\0", poil)
    assert len(loose_mismatches(text.replace(readings, swapped))[1]) == 2
    # R0's numbers in H1's row: the same task and columns, another row key
    wrong_row = r0.replace("| R0 |", "| H1 |")
    assert len(loose_mismatches(text.replace(readings, wrong_row))[1]) == 3
    claims = "2936.9 ± 19.3 against 2992.0 ± 20.6"  # a number in a claims cell
    assert claims in text
    changed = text.replace(claims, claims.replace("2936.9", "2963.9"))
    bad = loose_mismatches(changed)[1]
    assert len(bad) == 1 and bad[0].startswith("POIL is data-efficient") and "2963.9" in bad[0]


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


def test_the_beyond_block_is_what_poil_beyond_computes_from_the_stores():
    """The numbers and the recommendation of "Beyond the paper" are ``poil beyond``'s from the
    stores now, line for line (`poil beyond --refresh docs/REPORT.md` rewrites them)."""
    from poil.reproduce import beyond

    block = beyond.report_block(REPORT.read_text())
    assert any(line.startswith("| SimPO | R0 |") for line in block)  # not vacuous
    assert block == beyond.block_lines(ROOT / "results")


NUMBER = re.compile(r"(?<![\w.±])-?\d+\.\d+")
"""A decimal number (a "±0.999" clamp is the reading's definition, not a result)."""


BEYOND_VERDICT = "- **Which loss from one demonstration**"
"""The README's verdict beyond the paper: it quotes ``poil beyond``, the others ``poil claims``."""


def quoted_numbers(report: str, readme: str) -> tuple[list[str], list[str]]:
    """The numbers the at-a-glance table's deciding column and the README's verdicts on the
    paper's claims quote (each should be one that ``poil claims`` prints), and those of the
    README's verdict beyond the paper (``poil beyond``'s)."""
    glance = report.split("**At a glance**", 1)[1].split("\n\n")[1].splitlines()[2:]
    deciding = [_cells(line)[2] for line in glance]
    verdicts = readme.split("## The verdict", 1)[1].split("\n\n")[1].splitlines()
    beyond = [line for line in verdicts if line.startswith(BEYOND_VERDICT)]
    paper = [line for line in verdicts if line not in beyond]

    def numbers(lines: list[str]) -> list[str]:
        return NUMBER.findall("\n".join(lines).replace("−", "-"))

    return numbers([*deciding, *paper]), numbers(beyond)


def test_the_glance_block_and_the_readmes_verdicts_quote_poil_claims_and_beyond(tmp_path):
    from poil.reproduce.beyond import block_lines
    from poil.reproduce.claims import claims_lines

    claims = set(NUMBER.findall("\n".join(claims_lines(ROOT / "results", tmp_path))))
    beyond = set(NUMBER.findall("\n".join(block_lines(ROOT / "results"))))
    paper, beyond_quoted = quoted_numbers(REPORT.read_text(), (ROOT / "README.md").read_text())
    assert len(paper) > 30 and beyond_quoted  # not vacuous: every list was found
    assert [n for n in paper if n not in claims] == []
    assert [n for n in beyond_quoted if n not in beyond] == []


def test_refresh_rewrites_the_verbatim_tables_and_their_group_count(tmp_path):
    """A report whose verbatim table is stale (one number, the group count) gets the store's
    numbers back; a table with its own columns is left as it is."""
    fresh = "\n".join(readme_table.table_lines(str(ROOT / "results/table4_reading/full/table.csv")))
    renamed = "| task | POIL |\n|---|---|\n| door demos100 | 1.0 ± 0.0 |"
    stale_row = fresh.splitlines()[2]
    cell = next(c.strip() for c in stale_row.strip("|").split("|")[1:] if "±" in c)
    stale = fresh.replace(cell, "0.0 ± 0.0", 1)
    report = tmp_path / "REPORT.md"
    report.write_text(
        "Intro.\n\n(`poil readme-table results/table4_reading/full/table.csv`, "
        f"3 of 36 groups):\n\n{stale}\n\nProse.\n\n(`poil readme-table "
        f"results/table2/full/table.csv`):\n\n{renamed}\n"
    )
    done = readme_table.refresh(report, ROOT)
    assert done == [
        "results/table4_reading/full/table.csv: refreshed (12 rows)",
        "results/table2/full/table.csv: kept (its columns are the report's own)",
    ]
    text = report.read_text()
    assert fresh in text and "0.0 ± 0.0" not in text and renamed in text
    assert "`, 36 of 36 groups):" in text


def test_the_readme_form_of_a_table_keeps_the_columns_asked_for(tmp_path, capsys):
    table = tmp_path / "table.csv"
    table.write_text(
        "task,row,column,mean,std,seeds,paper_mean,paper_std\n"
        "pen,,BC · gauss,2703.72,25.91,3,2633,\n"
        "pen,,BC · tanh,,,,2633,\n"
        "door,,BC · gauss,,,,969,\n"
        "door,,BC · tanh,3000.0,1.0,3,,\n"
    )
    main(["readme-table", str(table), "--columns", " · gauss"])
    assert capsys.readouterr().out.splitlines() == [
        "| task / data | BC · gauss |",
        "|---|---|",
        "| pen | 2703.7 ± 25.9 (2633.0) |",
        "| door | — (969.0) |",
    ]


def test_readme_table_takes_a_table_or_a_report_to_refresh(tmp_path, capsys):
    for argv in ([], [str(tmp_path / "t.csv"), "--refresh", str(tmp_path / "R.md")]):
        with pytest.raises(SystemExit) as e:
            main(["readme-table", *argv])
        assert e.value.code == 2
        assert "name a table.csv or --refresh REPORT, one of the two" in capsys.readouterr().err
