"""The README's compact form of a rendered table: ours as mean ± std, the paper's mean in
brackets, '—' where a cell has not run yet (with the paper's number beside it).

    python scripts/readme_table.py results/table1/full/table.csv
    python scripts/readme_table.py results/table3/full/table.csv " · gauss"  # these columns
"""

from __future__ import annotations

import csv
import sys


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


def main(path: str, only: str = "") -> None:
    print("\n".join(table_lines(path, only)))


if __name__ == "__main__":
    main(*sys.argv[1:3])
