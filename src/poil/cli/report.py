"""``poil claims | beyond | index | readme-table``: what the results stores say, in the forms
docs/REPORT.md and results/README.md quote them. They read the stores and write nothing but
results/README.md's index (``index``), a report's captioned tables (``readme-table
--refresh``) and its "Beyond the paper" block and figure (``beyond --refresh --plot``)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import tyro


@dataclass(frozen=True)
class ClaimsArgs:
    """The paper's claims against the results stores: for each, the comparison that decides it
    (docs/REPORT.md's at-a-glance block); "pending" where a store is not done yet."""

    results: str = "results"
    """Where the experiments' results stores are."""
    work: str = "runs/reproduce"
    """Run directories of groups finished but not yet stored."""


@dataclass(frozen=True)
class BeyondArgs:
    """Which loss to use from one demonstration (docs/REPORT.md, "Beyond the paper"): per
    reading and loss, IQM [95% CI] and P(> BC) [95% CI] against BC over the slices both have,
    the runs in, the recommendation the numbers give per reading, and the readings' picks
    against each other; "not yet run" where a store or a loss is not in yet."""

    results: str = "results"
    """Where the experiments' results stores are."""
    plot: str | None = None
    """Also draw the intervals, one panel per reading, to this path, as PNG and SVG (e.g.
    results/report/which_loss.svg)."""
    refresh: Annotated[str | None, tyro.conf.arg(metavar="REPORT")] = None
    """Instead of printing the block: rewrite it between its markers in this report (e.g.
    docs/REPORT.md)."""


@dataclass(frozen=True)
class IndexArgs:
    """Rewrite the index of RESULTS/README.md: one row per store with its groups done, a link
    to its table and its core-hours (the hand-written part above the index stays)."""

    results: str = "results"
    """Where the experiments' results stores are (and the README.md the index goes into)."""
    work: str = "runs/reproduce"
    """The run directories `poil reproduce --work` uses (groups done are counted as `poil
    status` counts them)."""


@dataclass(frozen=True)
class ReadmeTableArgs:
    """Print a store's table.csv in the compact form docs/REPORT.md uses (ours as mean ± std,
    the paper's mean in brackets), or with --refresh rewrite a report's tables in that form."""

    table: Annotated[str | None, tyro.conf.Positional, tyro.conf.arg(metavar="[TABLE_CSV]")] = None
    """A rendered table, e.g. results/table1/full/table.csv."""
    columns: str = ""
    """Keep only the columns whose name contains this, e.g. " · gauss"."""
    refresh: Annotated[str | None, tyro.conf.arg(metavar="REPORT")] = None
    """Instead: rewrite, in this report (e.g. docs/REPORT.md), every table whose caption names
    `poil readme-table STORE/table.csv` and whose columns are the command's own, with the
    store's numbers now (paths relative to the current folder)."""

    def validate(self) -> None:
        if (self.table is None) == (self.refresh is None):
            raise ValueError("readme-table: name a table.csv or --refresh REPORT, one of the two")
        if self.refresh is not None and self.columns:
            raise ValueError("--columns: with a table.csv only, not with --refresh")


def run_claims(args: ClaimsArgs) -> None:
    from poil.reproduce.claims import claims_lines

    print("\n".join(claims_lines(Path(args.results), Path(args.work))))


def run_beyond(args: BeyondArgs) -> None:
    from poil.reproduce import beyond

    if args.plot is not None:
        from poil.reproduce.plot import losses_plot

        for path in losses_plot(beyond.beyond_rows(args.results), Path(args.plot)):
            print(path)
    if args.refresh is not None:
        print(beyond.refresh(Path(args.refresh), args.results))
    else:
        print("\n".join(beyond.block_lines(args.results)))


def run_index(args: IndexArgs) -> None:
    from poil.reproduce.results_index import write_index

    write_index(Path(args.results), args.work)


def run_readme_table(args: ReadmeTableArgs) -> None:
    from poil.reproduce.readme_table import refresh, table_lines

    if args.refresh is not None:
        print("\n".join(refresh(Path(args.refresh), Path.cwd())))
    else:
        print("\n".join(table_lines(args.table, args.columns)))
