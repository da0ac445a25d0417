"""``poil beyond``: docs/REPORT.md's "Beyond the paper", which loss to use from one
demonstration.

For each reading (R0, the default: ``table1_prefs``; the chosen one: ``table1_prefs_reading``)
and each loss of ``LOSSES``: its IQM of the normalised last-10 score [95% CI], BC's over the
same task slices, and P(loss > BC) [95% CI], compared by ``poil compare``'s code
(:func:`~poil.reproduce.compare_stores.compare_stores`, the claims' comparison) against the BC
of the same store, with how many of the loss's runs are in. A loss beats BC where both
intervals say so (:attr:`Row.verdict`); the recommendation is that rule's, its sentence filled
with the numbers; the separations are checked again with Bonferroni's correction for the
seven comparisons of a reading (:func:`corrected`); and the two readings' picks are compared
with each other by the same rule (:func:`across_readings`). A store not written yet, or a
loss not yet in it, is a row that says so.

The report's block between ``BEGIN`` and ``END`` is :func:`block_lines`' (``poil beyond
--refresh docs/REPORT.md``); tests/reproduce/test_report.py checks it against the stores.
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass, replace
from pathlib import Path

from poil.io import atomic_write_text
from poil.reproduce.aggregate import LEVEL, aggregates, format_ci
from poil.reproduce.compare_stores import compare_stores
from poil.reproduce.experiments import (
    CHOSEN_READING,
    PREFERENCE_METHODS,
    SCALES,
    get_experiment,
    groups,
    one_row_per_run,
    with_head,
)
from poil.reproduce.store import read_store, store_dir, store_path

METRIC = "last10_score"
BASELINE = "BC"
LOSSES = ("POIL λ=0", *(m for m, _, _ in PREFERENCE_METHODS), "BC + entropy")
"""The losses compared with BC, as the experiments' columns name them (without the reading)."""

CORRECTED_LEVEL = 1 - (1 - LEVEL) / len(LOSSES)
"""Bonferroni's level for a reading's comparisons with BC: each of the seven intervals at
1 - (1 - LEVEL) / 7, so that together they are wrong with probability at most 1 - LEVEL."""

BEGIN = "<!-- beyond: made by poil beyond, do not edit by hand -->"
END = "<!-- end of beyond -->"


@dataclass(frozen=True)
class Study:
    """The losses on Table 1's setting under one reading: an experiment's store."""

    reading: str
    experiment: str
    scale: str = "reduced"

    def method(self, loss: str) -> str:
        """The loss's column in the store (the reading named after it, but for R0)."""
        return loss if self.reading == "R0" else with_head(loss, self.reading)

    @property
    def label(self) -> str:
        return f"{self.experiment}:{self.scale}"


STUDIES = (Study("R0", "table1_prefs"), Study(CHOSEN_READING, "table1_prefs_reading"))

CI = tuple[float, float, float]
"""(point, low, high) of a 95% stratified-bootstrap interval."""


@dataclass(frozen=True)
class Row:
    """One loss under one reading: its runs in and, once it shares a slice with BC, its
    comparison with BC over the slices both have (BC's own row: its IQM over its slices)."""

    reading: str
    loss: str
    runs: int
    expected: int
    """Runs the experiment defines for the loss (its slices x the scale's seeds)."""
    slices: tuple[tuple[str, str], ...] = ()
    iqm: CI | None = None
    bc_iqm: CI | None = None
    p: CI | None = None
    """P(loss > BC) with its interval."""
    pending: str = ""
    """Why there is no comparison yet ("not yet run", ...)."""

    @property
    def verdict(self) -> str:
        """ "above" where the loss's IQM interval lies above BC's and P(> BC)'s above 0.5,
        "below" where both lie below, "not separated" otherwise; "" without a comparison."""
        if self.p is None or self.iqm is None or self.bc_iqm is None:
            return ""
        if self.iqm[1] > self.bc_iqm[2] and self.p[1] > 0.5:
            return "above"
        if self.iqm[2] < self.bc_iqm[1] and self.p[2] < 0.5:
            return "below"
        return "not separated"


def _against_bc(study: Study, loss: str, results: Path, level: float = LEVEL) -> dict:
    """``poil compare``'s entry for the study's ``loss`` against the study's own BC."""
    a, bc = (f"{study.label}:{study.method(name)}" for name in (loss, BASELINE))
    (e,) = compare_stores(a, [bc], results, METRIC, level)
    return e


def study_rows(study: Study, results: Path) -> list[Row]:
    """BC's row, then each loss's, of one study (every row pending while it has no store)."""
    exp = get_experiment(study.experiment)
    seeds = SCALES[study.scale].seeds
    cells = Counter(c.method for c in exp.cells)

    def row(loss: str, runs: int = 0, **found) -> Row:
        expected = cells[study.method(loss)] * seeds
        return Row(study.reading, loss, runs, expected, **found)

    path = store_path(results, study.experiment, study.scale)
    if not path.is_file():
        return [row(loss, pending="not yet run (no store)") for loss in (BASELINE, *LOSSES)]
    scores = [
        r for r in one_row_per_run(read_store(path), SCALES[study.scale]) if r["metric"] == METRIC
    ]
    runs = Counter(r["method"] for r in scores)
    bc = study.method(BASELINE)
    own = aggregates([r for r in scores if r["method"] == bc], bc)
    if bc not in own["methods"]:
        out = [row(BASELINE, pending="not yet run")]
    else:
        ci = own["methods"][bc]
        out = [row(BASELINE, runs[bc], slices=tuple(own["slices"]), iqm=(ci["iqm"], *ci["ci95"]))]
    for loss in LOSSES:
        method = study.method(loss)
        if not runs[method]:
            out.append(row(loss, pending="not yet run"))
            continue
        if not runs[bc]:
            out.append(row(loss, runs[method], pending="BC not yet run"))
            continue
        e = _against_bc(study, loss, results)
        if not e["slices"]:
            out.append(row(loss, runs[method], pending="no slice shared with BC yet"))
            continue
        found = {"slices": tuple(e["slices"]), "iqm": e["a_iqm"], "bc_iqm": e["b_iqm"]}
        out.append(row(loss, runs[method], p=e["p_a_better_ci"], **found))
    return out


def beyond_rows(results: str | Path = "results") -> list[Row]:
    """Every study's rows (``STUDIES``' order)."""
    return [r for study in STUDIES for r in study_rows(study, Path(results))]


def _p(p: CI) -> str:
    return f"{p[0]:.2f} [{p[1]:.2f}, {p[2]:.2f}]"


def _where(r: Row) -> str:
    tasks = ", ".join(dict.fromkeys(t for t, _ in r.slices))
    return f"over the {len(r.slices)} slice{'s' * (len(r.slices) != 1)} both have ({tasks})"


def study_line(study: Study, rows: list[Row], results: Path) -> str:
    """What of a study is in: its groups done (the store's provenance) and runs."""
    mine = [r for r in rows if r.reading == study.reading]
    runs, expected = sum(r.runs for r in mine), sum(r.expected for r in mine)
    total = len(groups(get_experiment(study.experiment).cells))
    prov = store_dir(results, study.experiment, study.scale) / "provenance.json"
    if not runs and not prov.is_file():
        return f"- {study.reading} (`{study.label}`): no store yet ({total} groups)."
    done = len(json.loads(prov.read_text()).get("groups", {})) if prov.is_file() else "?"
    return (
        f"- {study.reading} (`{study.label}`): {done} of {total} groups, {runs} of {expected} "
        f"runs of these {len(mine)} columns"
    ) + (" (partial)." if runs < expected else ".")


def table_lines(rows: list[Row]) -> list[str]:
    """One row per loss and reading, the readings of a loss together."""
    lines = [
        "| loss | reading | runs in | slices | IQM [95% CI] | BC's IQM, same slices | "
        "P(> BC) [95% CI] | against BC |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for loss in (BASELINE, *LOSSES):
        for r in (r for r in rows if r.loss == loss):
            runs = f"{r.runs} of {r.expected}"
            if r.iqm is None:
                cells = ["—", r.pending, "—", "—", "—"]
            elif r.loss == BASELINE:
                cells = [str(len(r.slices)), format_ci(r.iqm), "—", "—", "the reference"]
            else:
                assert r.bc_iqm is not None and r.p is not None
                cells = [
                    str(len(r.slices)),
                    format_ci(r.iqm),
                    format_ci(r.bc_iqm),
                    _p(r.p),
                    r.verdict,
                ]
            lines.append(f"| {r.loss} | {r.reading} | {runs} | " + " | ".join(cells) + " |")
    return lines


def _above(compared: list[Row]) -> list[Row]:
    """The losses the rule puts above BC, the highest lower bound of P(> BC) first."""
    return sorted((r for r in compared if r.verdict == "above"), key=lambda r: -r.p[1])


def choice(rows: list[Row], reading: str) -> str | None:
    """The loss the rule picks under ``reading``: its first loss above BC, else BC; None
    while no loss of it is compared with BC."""
    compared = [r for r in rows if r.reading == reading and r.loss != BASELINE and r.p]
    if not compared:
        return None
    above = _above(compared)
    return above[0].loss if above else BASELINE


def across_readings(rows: list[Row], results: str | Path = "results") -> str:
    """The two readings' picks against each other over the slices both have, by the same rule:
    which head and loss to train from one demonstration."""
    picks = [(study, choice(rows, study.reading)) for study in STUDIES]
    head = "- Across readings"
    if any(loss is None for _, loss in picks):
        return f"{head}: not yet, a reading has no loss compared with BC."
    if any(r.runs < r.expected for r in rows):
        head += " (so far)"
    (a_study, a_loss), (b_study, b_loss) = picks
    a = f"{a_study.label}:{a_study.method(a_loss)}"
    b = f"{b_study.label}:{b_study.method(b_loss)}"
    (e,) = compare_stores(a, [b], Path(results), METRIC)
    names = f"{a_loss} under {a_study.reading} against {b_loss} under {b_study.reading}"
    if not e["slices"]:
        return f"{head}: {names}: no slice shared yet."
    pair = Row("", a_loss, 0, 0, tuple(e["slices"]), e["a_iqm"], e["b_iqm"], e["p_a_better_ci"])
    numbers = (
        f"IQM {format_ci(pair.iqm)} against {format_ci(pair.bc_iqm)} {_where(pair)}, "
        f"P({a_study.reading}'s > {b_study.reading}'s) = {_p(pair.p)}"
    )
    if pair.verdict == "above":
        return f"{head}: use {a_loss} under {a_study.reading}: {names}, {numbers}."
    if pair.verdict == "below":
        return f"{head}: use {b_loss} under {b_study.reading}: {names}, {numbers}."
    return f"{head}: {names} are not separated: {numbers}."


def corrected(rows: list[Row], results: str | Path = "results") -> str:
    """The rule's separations again with every interval at ``CORRECTED_LEVEL``: one of seven
    comparisons separated at 95% each can be chance, and this says which survive."""
    head = (
        f"- Corrected for the {len(LOSSES)} losses each reading compares with BC (Bonferroni, "
        f"every interval at {CORRECTED_LEVEL:.1%})"
    )
    separated = [r for r in rows if r.verdict in ("above", "below")]
    if not separated:
        return f"{head}: nothing to correct, no loss is separated."
    parts = []
    for r in separated:
        study = next(s for s in STUDIES if s.reading == r.reading)
        e = _against_bc(study, r.loss, Path(results), CORRECTED_LEVEL)
        again = replace(r, iqm=e["a_iqm"], bc_iqm=e["b_iqm"], p=e["p_a_better_ci"])
        kept = f"still {r.verdict} BC" if again.verdict == r.verdict else "not separated"
        parts.append(
            f"under {r.reading}, {r.loss}'s IQM {format_ci(again.iqm)} against BC's "
            f"{format_ci(again.bc_iqm)}, P(> BC) = {_p(again.p)}: {kept}"
        )
    return f"{head}: " + "; ".join(parts) + "."


def recommendation(rows: list[Row]) -> list[str]:
    """Per reading, the loss to use from one demonstration, by the rule of ``Row.verdict``:
    the losses above BC (highest lower bound of P first), else BC (and the loss of highest
    P(> BC)), with the numbers that decide it and what is not in yet."""
    out = []
    for reading in dict.fromkeys(r.reading for r in rows):
        mine = [r for r in rows if r.reading == reading]
        losses = [r for r in mine if r.loss != BASELINE]
        compared = [r for r in losses if r.p is not None]
        runs, expected = sum(r.runs for r in mine), sum(r.expected for r in mine)
        head = f"- {reading}"
        if runs < expected:
            head += f" (so far {runs} of {expected} runs in)" if runs else " (no run in yet)"
        if not compared:
            out.append(f"{head}: nothing to recommend yet, no loss compared with BC.")
            continue
        above = _above(compared)
        if above:
            text = (
                f"{head}: from one demonstration use {' or '.join(r.loss for r in above)}: "
                + "; ".join(
                    f"{r.loss}'s IQM {format_ci(r.iqm)} lies above BC's {format_ci(r.bc_iqm)} "
                    f"{_where(r)} and its P(> BC) = {_p(r.p)} excludes 0.5"
                    for r in above
                )
            )
        else:
            best = max(compared, key=lambda r: (r.p[0], r.p[1]))
            text = (
                f"{head}: none beats BC from one demonstration, so BC stays the loss to use: "
                "no loss has both its IQM interval above BC's and its P(> BC) interval above "
                f"0.5; the highest P(> BC) is {best.loss}'s, {_p(best.p)}, its IQM "
                f"{format_ci(best.iqm)} against BC's {format_ci(best.bc_iqm)} {_where(best)}"
            )
        below = [r for r in compared if r.verdict == "below"]
        if below:
            text += "; below BC: " + ", ".join(f"{r.loss} (P = {_p(r.p)})" for r in below)
        waiting = [r.loss for r in losses if r.p is None]
        if waiting:
            text += "; not compared yet: " + ", ".join(waiting)
        out.append(text + ".")
    return out


def block_lines(results: str | Path = "results") -> list[str]:
    """The report's block: what each study has in, the table, the recommendation."""
    results = Path(results)
    rows = beyond_rows(results)
    scales = [SCALES[name] for name in dict.fromkeys(s.scale for s in STUDIES)]
    at = "; ".join(f"{s.name} scale, {s.steps} steps, {s.seeds} seeds" for s in scales)
    return [
        f"What is in ({at}; the normalised last-10 score):",
        "",
        *(study_line(s, rows, results) for s in STUDIES),
        "",
        *table_lines(rows),
        "",
        "Which loss from one demonstration (the rule: IQM interval above BC's over the same "
        "slices and P(> BC)'s interval above 0.5):",
        "",
        *recommendation(rows),
        corrected(rows, results),
        across_readings(rows, results),
    ]


def report_block(text: str) -> list[str]:
    """The lines between ``BEGIN`` and ``END`` in a report's text ([] where it has none)."""
    if BEGIN not in text:
        return []
    return text.split(BEGIN, 1)[1].split(END, 1)[0].strip("\n").splitlines()


def refresh(report: Path, results: str | Path = "results") -> str:
    """Rewrite the block between ``report``'s markers with the stores' numbers now."""
    text = report.read_text()
    if BEGIN not in text or END not in text.split(BEGIN, 1)[1]:
        raise ValueError(f"{report}: no beyond block: put {BEGIN!r} and {END!r} where it goes")
    head, rest = text.split(BEGIN, 1)
    tail = rest.split(END, 1)[1]
    lines = block_lines(results)
    body = "\n".join(lines)
    atomic_write_text(report, f"{head}{BEGIN}\n\n{body}\n\n{END}{tail}")
    return f"{report}: beyond block refreshed ({len(lines)} lines)"
