"""The experiment model: cells (method x task x data), scales, experiments, and the groups
their cells train in.

A cell is one row-column entry of a table: a method (an algorithm with fixed hyper-parameters
and options) on one task and one slice of data, trained for the scale's steps with the scale's
seeds. Cells that share an algorithm, a dataset slice and the static options train together as
members of one program (see :func:`groups`)."""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass, field
from typing import Any

from poil.algos import REGISTRY
from poil.training.config import selection_label


@dataclass(frozen=True)
class DataSpec:
    """Demonstrations that ``poil collect`` makes from one of ``../shared/experts``."""

    expert: str
    """Path relative to the experts directory."""
    task: str
    episodes: int
    actions: str  # "mean" | "sample"
    seed: int = 0

    @property
    def dataset_id(self) -> str:
        stem = self.expert.rsplit("/", 1)[-1].removesuffix(".npz")
        return f"poil-reproduce/{self.task}/{stem}-{self.actions}-{self.episodes}ep-s{self.seed}-v0"


@dataclass(frozen=True)
class Cell:
    experiment: str
    method: str
    """The label in the table (e.g. 'POIL λ=0')."""
    algo: str
    task: str
    data: DataSpec
    traj: int | None = None
    demos: int | None = None
    hparams: tuple[tuple[str, float], ...] = ()
    options: tuple[tuple[str, Any], ...] = ()
    head: str = "gauss"
    split: tuple[str, ...] = ()
    """Hyper-parameters whose every value trains as a program of its own: a grid too large to
    finish in one sitting (a fresh machine keeps no checkpoint) trains in parts."""

    @property
    def selection(self) -> str:
        return selection_label(self.traj, self.demos)

    @property
    def missing(self) -> bool:
        """The algorithm is not implemented (reported as missing, never skipped silently)."""
        return self.algo not in REGISTRY


@dataclass(frozen=True)
class Scale:
    name: str
    steps: int
    seeds: int
    eval_every: int
    eval_dense_every: int
    eval_dense_window: int
    eval_episodes: int
    max_demos: int | None = None
    """Cap on demonstrations (and collected episodes) at this scale."""

    def demos_trained(self, demos: int | None) -> int | None:
        """The demonstrations a cell of ``demos`` trains on at this scale (capped)."""
        if demos is None or self.max_demos is None:
            return demos
        return min(demos, self.max_demos)

    def selection_trained(self, selection: str) -> str:
        """A store row's selection (``demos5000``) as trained at this scale (``demos3`` at
        smoke): rows that agree on it, their method, task and seed are one run's numbers."""
        if selection.startswith("demos") and selection[5:].isdigit():
            return f"demos{self.demos_trained(int(selection[5:]))}"
        return selection


def one_row_per_run(rows: list[dict[str, Any]], scale: Scale) -> list[dict[str, Any]]:
    """``rows`` with the cells that are the same run at ``scale`` counted once (the first), under
    the selection they trained on: at smoke, Table 4's six demonstration counts are one run of 3
    demonstrations, one slice for the aggregates and comparisons, not six."""
    if scale.max_demos is None:
        return rows
    seen, out = set(), []
    for r in rows:
        selection = scale.selection_trained(r["selection"])
        key = (r["method"], r.get("hparams"), r["task"], selection, r["seed"], r["step"])
        key += (r["metric"],)
        if key not in seen:
            seen.add(key)
            out.append({**r, "selection": selection})
    return out


SCALES = {
    "smoke": Scale("smoke", 200, 1, 100, 100, 100, 1, max_demos=3),
    # Reduced shortens training only: Table 4 is about the number of demonstrations, and the
    # data costs minutes to collect against hours to train on it.
    "reduced": Scale("reduced", 20_000, 3, 5_000, 1_000, 5_000, 10),
    "full": Scale("full", 100_000, 3, 10_000, 1_000, 10_000, 10),
}


@dataclass(frozen=True)
class Experiment:
    name: str
    section: str
    title: str
    cells: tuple[Cell, ...]
    layout: str = "task_traj"
    """How ``poil table`` lays it out: 'task_traj' (rows task x traj), 'task' (rows task),
    'task_demos' (rows task x demos), 'beta_lambda' (Figure 2), 'reading' (rows task x data x
    reading, columns the method; the column name is 'method · reading')."""
    notes: tuple[str, ...] = field(default_factory=tuple)
    reference: str | None = None
    """The method the aggregates compare every other against (P(reference > method))."""
    comparisons: tuple[tuple[str, str], ...] = ()
    """Pairs (a, b) that ``poil table`` also compares head to head (P(a > b) over the slices
    both have), e.g. POIL against BC on the same policy head."""
    paper_numbers: str | tuple[str, ...] | None = ""
    """Whose paper numbers stand beside ours: "" this experiment's, another experiment's name
    (the same setting) or several (the first that has a number wins), or None (the paper has no
    such setting)."""

    @property
    def missing_methods(self) -> list[str]:
        """'method (algo)' of every cell whose algorithm is not implemented."""
        return sorted({f"{c.method} ({c.algo})" for c in self.cells if c.missing})


def hp_items(**kw: float) -> tuple[tuple[str, float], ...]:
    return tuple(sorted(kw.items()))


def opt_items(**kw: Any) -> tuple[tuple[str, Any], ...]:
    return tuple(sorted(kw.items()))


HEAD_SEP = " · "
"""Between a method and its policy head in a column name ('BC · tanh'); the paper's numbers are
looked up by the part before it."""


def with_head(method: str, head: str) -> str:
    return f"{method}{HEAD_SEP}{head}"


_ASCII = {"λ": ("lambda", "lam"), "ε": ("eps", "e"), "′": ("'", "p"), "μ": ("mu", "u")}
"""How a method name's Greek letters and prime are typed without them."""


def _plain(name: str) -> str:
    """A name compared loosely: case folded, the head separator (``·``, or ``.`` typed for
    it) and spaces around ``=`` and ``,`` dropped (``poil lambda=0 H1eps`` for ``POIL λ=0 ·
    H1ε``)."""
    words = [w for w in name.replace(HEAD_SEP.strip(), " ").casefold().split() if w != "."]
    return " ".join(words).replace(" =", "=").replace("= ", "=").replace(" ,", ",")


def method_named(typed: str, known: set[str] | list[str]) -> str:
    """The method of ``known`` that ``typed`` names: itself, or its name typed in ASCII
    (``lambda`` or ``lam`` for λ, ``eps`` or ``e`` for ε, ``'`` or ``p`` for ′, ``mu`` or ``u``
    for μ, any case, ``·`` left out); ``typed`` unchanged where none matches (the caller says
    what is known)."""
    if typed in known:
        return typed
    spellings: dict[str, set[str]] = {}
    for name in known:
        forms = [name]
        for letter, typings in _ASCII.items():
            forms = (
                [f.replace(letter, t) for f in forms for t in typings] if letter in name else forms
            )
        for form in forms:
            spellings.setdefault(_plain(form), set()).add(name)
    found = spellings.get(_plain(typed), set())
    return next(iter(found)) if len(found) == 1 else typed


def head_comparisons(
    methods: tuple[str, ...], baseline: str, heads: tuple[str, ...] = ("gauss", "tanh")
) -> tuple[tuple[str, str], ...]:
    """Each method against the baseline on the same head, then every method (baseline first)
    on each other head against itself on the first: the two questions a head comparison asks."""
    same = tuple((with_head(m, h), with_head(baseline, h)) for h in heads for m in methods)
    across = tuple(
        (with_head(m, h), with_head(m, heads[0])) for m in (baseline, *methods) for h in heads[1:]
    )
    return same + across


def paper_method(column: str) -> str:
    return column.split(HEAD_SEP)[0]


@dataclass(frozen=True)
class Group:
    """Cells that train as members of one program: one algorithm, dataset slice and options."""

    key: str
    cells: tuple[Cell, ...]
    grid: dict[str, tuple[float, ...]]


def _group_key(cell: Cell) -> tuple:
    part = tuple((n, dict(cell.hparams)[n]) for n in cell.split)
    return (cell.algo, cell.task, cell.data, cell.traj, cell.demos, cell.options, cell.head, part)


def groups(cells: tuple[Cell, ...] | list[Cell]) -> list[Group]:
    """Group cells by everything but their traced hyper-parameters. A group's members are the
    product of its cells' hyper-parameter values; where that product would add settings no cell
    asked for, the cells train separately. Cells that set different hyper-parameters (one a
    learning rate, another none: the algorithm's default) form separate groups, whose keys name
    the hyper-parameters the others leave at their default."""
    by_key: dict[tuple, dict[tuple[str, ...], list[Cell]]] = {}
    for cell in cells:
        if not cell.missing:
            names = tuple(sorted(k for k, _ in cell.hparams))
            by_key.setdefault(_group_key(cell), {}).setdefault(names, []).append(cell)
    out = []
    for key, parts in by_key.items():
        common = set.intersection(*(set(names) for names in parts))
        for names, members in parts.items():
            values = {n: tuple(sorted({dict(c.hparams)[n] for c in members})) for n in names}
            settings = {tuple(dict(c.hparams)[n] for n in names) for c in members}
            product = set(itertools.product(*values.values())) if names else {()}
            if settings == product:
                extra = tuple((n, ",".join(map(str, values[n]))) for n in names if n not in common)
                out.append(Group(_key_text(key, extra), tuple(members), values))
            else:
                for c in members:
                    grid = {k: (v,) for k, v in c.hparams}
                    out.append(Group(_key_text(key, c.hparams), (c,), grid))
    first = {}  # the experiment's order is the queue's: each group where its first cell is
    for i, cell in enumerate(cells):
        first.setdefault(cell, i)
    return sorted(out, key=lambda g: first[g.cells[0]])


def _key_text(key: tuple, hparams: tuple = ()) -> str:
    algo, task, data, traj, demos, options, head, part = key
    parts = [algo, task, data.dataset_id.split("/")[-1], selection_label(traj, demos), head]
    parts += [f"{k}={v}" for k, v in options] + [f"{k}={v}" for k, v in hparams]
    parts += [f"part {k}={v}" for k, v in part]
    return json.dumps(parts, ensure_ascii=True)
