"""The paper's experiments as data: cells (method x task x data), scales, and the data they need.

A cell is one row-column entry of a table: a method (an algorithm with fixed hyper-parameters
and options) on one task and one slice of data, trained for the scale's steps with the scale's
seeds. Cells that share an algorithm, a dataset slice and the static options train together as
members of one program (see :func:`groups`). Sections cited are the paper's
(``../shared/paper/poil-paper.md``).
"""

from __future__ import annotations

import dataclasses
import itertools
import json
from dataclasses import dataclass, field
from typing import Any

from poil.algos import REGISTRY
from poil.train.config import selection_label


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


def _hp(**kw: float) -> tuple[tuple[str, float], ...]:
    return tuple(sorted(kw.items()))


def _opt(**kw: Any) -> tuple[tuple[str, Any], ...]:
    return tuple(sorted(kw.items()))


# Table 1 data: the GAIL-era (Berkeley) experts, the lineage of ValueDICE's demonstrations.
MUJOCO = {
    "halfcheetah": DataSpec("mujoco/alternates/halfcheetah_berkeley.npz", "halfcheetah", 3, "mean"),
    "hopper": DataSpec("mujoco/hopper.npz", "hopper", 3, "mean"),
    "walker2d": DataSpec("mujoco/alternates/walker2d_berkeley.npz", "walker2d", 3, "mean"),
}
# Beyond the paper: the stronger TQC experts (rl-baselines3-zoo) where they finish every v5
# episode; Hopper's TQC expert falls in about a third of its episodes, so Hopper has none here.
MUJOCO_TQC = {
    "halfcheetah": DataSpec("mujoco/halfcheetah.npz", "halfcheetah", 3, "mean"),
    "walker2d": DataSpec("mujoco/walker2d.npz", "walker2d", 3, "mean"),
}
# D4RL's Adroit expert data: DAPG experts, sampled actions clipped, 5000 episodes.
ADROIT = {
    t: DataSpec(f"adroit/{t}.npz", t, 5000, "sample") for t in ("pen", "hammer", "door", "relocate")
}

TABLE1_METHODS = (
    ("BC", "bc", _hp(), _opt()),
    ("IQ-Learn", "iq_learn", _hp(), _opt()),
    ("MCNN", "mcnn", _hp(), _opt()),
    ("O-DICE", "odice", _hp(), _opt()),
    ("POIL λ=1", "poil", _hp(beta=0.2, lam=1.0), _opt()),
    ("POIL λ=0", "poil", _hp(beta=0.2, lam=0.0), _opt()),
)


HEAD_SEP = " · "
"""Between a method and its policy head in a column name ('BC · tanh'); the paper's numbers are
looked up by the part before it."""


def with_head(method: str, head: str) -> str:
    return f"{method}{HEAD_SEP}{head}"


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


def _single_demo_cells(
    experiment: str,
    methods: Any,
    data: dict[str, DataSpec] = MUJOCO,
    heads: tuple[str, ...] | None = None,
) -> tuple[Cell, ...]:
    """Table 1's matrix: every task of ``data`` x traj 1-3 x method, and x head when ``heads``
    is given (the column then names the head)."""
    return tuple(
        Cell(experiment, m if heads is None else with_head(m, head), algo, task, spec,
             traj=traj, hparams=hp, options=opt, head=head)
        for task, spec in data.items()
        for traj in (1, 2, 3)
        for m, algo, hp, opt in methods
        for head in heads or ("gauss",)
    )  # fmt: skip


def _table1() -> Experiment:
    cells = _single_demo_cells("table1", TABLE1_METHODS)
    title = "Single demonstration, MuJoCo (beta 0.2)"
    return Experiment("table1", "4.1", title, cells, reference="POIL λ=0")


def _table2() -> Experiment:
    methods = [(m, a, hp, o) for m, a, hp, o in TABLE1_METHODS if a != "poil"]
    methods += [
        ("POIL λ=1", "poil", _hp(beta=1.0, lam=1.0), _opt()),
        ("POIL λ=0", "poil", _hp(beta=1.0, lam=0.0), _opt()),
        # The paper does not say whether gradients flow through the sampled negative; on
        # Adroit (beta 1, 24-30 action dimensions) that choice decides whether POIL learns.
        ("POIL λ=0 detach", "poil", _hp(beta=1.0, lam=0.0), _opt(negative_grad="detach")),
    ]
    cells = tuple(
        Cell("table2", m, a, task, ADROIT[task], demos=5000, hparams=hp, options=o)
        for task in ADROIT
        for m, a, hp, o in methods
    )
    title = "Adroit, 5000 demonstrations (beta 1)"
    notes = (
        "'POIL λ=0 detach' (negative_grad=detach, Table 3's 'POIL detach') is beyond the paper.",
    )
    return Experiment("table2", "4.2", title, cells, "task", notes, reference="POIL λ=0")


def _table3() -> Experiment:
    variants = (
        ("BC", "bc", _hp(), _opt()),
        ("POIL", "poil", _hp(beta=1.0, lam=0.0), _opt()),
        ("POIL w/o sigmoid", "poil", _hp(beta=1.0, lam=0.0), _opt(sigmoid=False)),
        ("POIL w/o stochastic", "poil", _hp(beta=1.0, lam=0.0), _opt(negative="mean")),
        ("POIL w/o both", "poil", _hp(beta=1.0, lam=0.0), _opt(negative="mean", sigmoid=False)),
        ("POIL detach", "poil", _hp(beta=1.0, lam=0.0), _opt(negative_grad="detach")),
    )
    cells = tuple(
        Cell(
            "table3",
            with_head(m, head),
            a,
            task,
            ADROIT[task],
            demos=5000,
            hparams=hp,
            options=o,
            head=head,
        )
        for task in ADROIT
        for m, a, hp, o in variants
        for head in ("gauss", "tanh")
    )
    return Experiment(
        "table3",
        "4.3.1",
        "Component analysis on Adroit (POIL λ=0, beta 1), both policy heads",
        cells,
        "task",
        ("'POIL detach' (negative_grad=detach) and the tanh head are beyond the paper.",),
        reference=with_head("POIL", "gauss"),
        comparisons=head_comparisons(("POIL", "POIL detach"), "BC"),
    )


def _table4() -> Experiment:
    poil = _hp(beta=1.0, lam=0.0)
    methods = (
        ("MCNN+MLP", "mcnn", _hp(), _opt()),
        ("POIL", "poil", poil, _opt()),
        ("POIL detach", "poil", poil, _opt(negative_grad="detach")),  # as in Table 2
    )
    cells = tuple(
        Cell("table4", m, a, task, ADROIT[task], demos=n, hparams=hp, options=o)
        for task in ("door", "pen")
        for n in (100, 500, 1000, 2000, 4000, 5000)
        for m, a, hp, o in methods
    )
    notes = ("'POIL detach' (negative_grad=detach) is beyond the paper.",)
    return Experiment(
        "table4", "4.3.3", "Number of demonstrations (door, pen)", cells, "task_demos", notes
    )


def _figure2() -> Experiment:
    cells = tuple(
        Cell(
            "fig2",
            f"β={b} λ={lam}",
            "poil",
            task,
            MUJOCO[task],
            traj=1,
            hparams=_hp(beta=b, lam=lam),
        )
        for task in MUJOCO
        for b in (0.1, 0.2, 0.5, 0.8, 1.0)
        for lam in (0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 3.0)
    )
    return Experiment("fig2", "4.3.2", "POIL over beta x lambda (traj 1)", cells, "beta_lambda")


def _table1_heads() -> Experiment:
    """Beyond the paper: Table 1's BC and POIL with both policy heads (the Gaussian runs are
    Table 1's own: same groups, same run directories)."""
    methods = [m for m in TABLE1_METHODS if m[1] in ("bc", "poil")]
    cells = _single_demo_cells("table1_heads", methods, heads=("gauss", "tanh"))
    title = "Table 1 with both policy heads: BC and POIL (beta 0.2)"
    notes = ("Beyond the paper: the head decides the BC-versus-POIL gap (docs/REPORT.md).",)
    return Experiment(
        "table1_heads",
        "4.1",
        title,
        cells,
        notes=notes,
        reference=with_head("POIL λ=0", "gauss"),
        comparisons=head_comparisons(("POIL λ=0", "POIL λ=1"), "BC"),
        paper_numbers="table1",
    )


PREFERENCE_METHODS = (
    ("SimPO", "simpo", _hp()),
    ("SLiC-HF", "slic_hf", _hp()),
    ("RRHF", "rrhf", _hp()),
    ("ORPO", "orpo", _hp()),
    ("DPO (BC reference)", "dpo", _hp(beta=0.2)),
)
"""Beyond the paper: the reference-free preference losses of the paper's first version and DPO
with a frozen BC reference (label, algorithm, hyper-parameters). DPO takes POIL's beta (0.2);
the others keep their own defaults (their beta scales another quantity: poil.algos.preference)."""


def _table1_preferences() -> Experiment:
    """Beyond the paper: the preference losses (``PREFERENCE_METHODS``) and BC with an entropy
    bonus on Table 1's setting, beside Table 1's BC and POIL."""
    methods = [m for m in TABLE1_METHODS if m[1] in ("bc", "poil")] + [
        *((m, a, hp, _opt()) for m, a, hp in PREFERENCE_METHODS),
        ("BC + entropy", "bc_ent", _hp(), _opt()),
    ]
    cells = _single_demo_cells("table1_prefs", methods)
    title = "Preference losses and BC + entropy on Table 1's setting"
    notes = ("Beyond the paper; BC and POIL are Table 1's runs.",)
    return Experiment(
        "table1_prefs",
        "4.1",
        title,
        cells,
        notes=notes,
        reference="POIL λ=0",
        paper_numbers="table1",
    )


def _table1_tqc() -> Experiment:
    """Beyond the paper: Table 1 with demonstrations of the stronger TQC experts (HalfCheetah
    and Walker2d: see ``MUJOCO_TQC``)."""
    cells = _single_demo_cells("table1_tqc", TABLE1_METHODS, MUJOCO_TQC)
    title = "Table 1 with the TQC experts' demonstrations (HalfCheetah, Walker2d)"
    notes = ("Beyond the paper: experts of rl-baselines3-zoo, about 12.0k and 4.5k return.",)
    return Experiment(
        "table1_tqc", "4.1", title, cells, notes=notes, reference="POIL λ=0", paper_numbers=None
    )


@dataclass(frozen=True)
class Reading:
    """One reading of what the paper leaves unstated: how every method's policy, POIL's
    negative, the optimiser or the demonstrations are built (issue "readings": each is one
    change from R0, the default, unless its summary says otherwise)."""

    name: str
    summary: str
    head: str = "gauss"
    policy: tuple[tuple[str, Any], ...] = ()
    """Options of every method's policy (``log_std``)."""
    negative: tuple[tuple[str, Any], ...] = ()
    """POIL's options for its sampled negative (``negative_grad``); the mean negative of
    'w/o stochastic' stays differentiable under every reading."""
    hparams: tuple[tuple[str, float], ...] = ()
    """Hyper-parameters of every method (``lr``)."""
    mujoco: tuple[tuple[str, DataSpec], ...] = tuple(MUJOCO.items())
    """Table 1's task -> data under this reading (traj 1 of each)."""
    adroit: bool = True
    """Whether the reading applies to door and pen (readings about MuJoCo data do not)."""


def _berkeley(task: str, actions: str = "mean") -> DataSpec:
    return dataclasses.replace(MUJOCO[task], actions=actions)


_TQC = (
    ("halfcheetah", MUJOCO_TQC["halfcheetah"]),
    ("hopper", DataSpec("mujoco/alternates/hopper_zoo_tqc.npz", "hopper", 3, "mean")),
    ("walker2d", MUJOCO_TQC["walker2d"]),
)
_TANH_DETACH = {"head": "tanh", "negative": _opt(negative_grad="detach")}
_V4 = tuple((f"{t}-v4", dataclasses.replace(MUJOCO[t], task=f"{t}-v4")) for t in MUJOCO)
READINGS = (
    Reading("R0", "gauss head, reparameterised negative (poil's default)"),
    Reading("H1", "tanh head, detached negative (PyTorch's dist.sample())", **_TANH_DETACH),
    # Added: H1's known failure is the expert actions at exactly +-1 (log pi(a_E|s) then set by
    # tanh_eps); the TQC experts' tanh outputs never reach the bounds, so H1 on them tests the
    # tanh reading without that failure.
    Reading("H1+H2", "H1 on the TQC experts' demonstrations", mujoco=_TQC, adroit=False,
            **_TANH_DETACH),
    Reading("H1′", "H1 with a state-independent log-std vector", policy=_opt(log_std="vector"),
            **_TANH_DETACH),
    Reading("H5", "Adam's default learning rate 1e-3", hparams=_hp(lr=1e-3)),
    Reading("H2", "demonstrations of the TQC experts (no action at +-1)", mujoco=_TQC,
            adroit=False),
    Reading("H3", "stochastic demonstrations: the GAIL-era experts' sampled actions, clipped",
            mujoco=tuple((t, _berkeley(t, "sample")) for t in MUJOCO), adroit=False),
    Reading("H4", "the v4 model files: data, training and evaluation on *-v4",
            mujoco=_V4, adroit=False),
    # Added after the screen: H1 gives the ordering and the collapse, H4 Walker2d's levels.
    Reading("H1+H4", "H1 on the v4 model files", mujoco=_V4, adroit=False, **_TANH_DETACH),
    # Added after H1's full-scale door runs: BC and POIL fail there (16% of the demonstrations'
    # action components sit at +-1, which atanh(1 - 1e-6) = 7.25 puts far out), and a probe
    # of BC on door with a wider margin learned (docs/REPORT.md). PyTorch code that scores given
    # actions under a tanh policy commonly clamps them to +-0.999 before atanh.
    Reading("H1ε", "H1 with actions clamped to ±0.999 before atanh (tanh_eps 1e-3)",
            policy=_opt(tanh_eps=1e-3), **_TANH_DETACH),
    # Added after H1ε's full-scale Table 1: Walker2d is its slice furthest from the paper, and
    # the v4 files lifted POIL there under H1 (H1+H4); HalfCheetah-v4 and Hopper-v4 gave v5's
    # numbers to the first decimal under R0 and H1, so Walker2d only.
    Reading("H1ε+H4", "H1ε on Walker2d-v4", mujoco=_V4[2:], adroit=False,
            policy=_opt(tanh_eps=1e-3), **_TANH_DETACH),
    # Added after the Walker2d probe (docs/REPORT.md, "Table 1 under H1ε"): BC's likelihood on
    # the tanh head scores the paper's Walker2d traj 1 BC at a ±0.99 clamp (884.5 against
    # 881.2 at full scale) where ±0.999 gives 388.6; one slice, so screened on the five.
    Reading("H1ε0.01", "H1 with actions clamped to ±0.99 before atanh (tanh_eps 1e-2)",
            policy=_opt(tanh_eps=1e-2), **_TANH_DETACH),
)  # fmt: skip
READING_VARIANTS = (
    ("POIL w/o sigmoid", _opt(sigmoid=False)),
    ("POIL w/o stochastic", _opt(negative="mean")),
    ("POIL w/o both", _opt(negative="mean", sigmoid=False)),
)
"""Table 3's ablations, run on door and pen under every reading that applies to Adroit."""


def _poil_options(r: Reading, extra: tuple = ()) -> tuple:
    """POIL's options under a reading: its policy, its negative, then the variant's own (the
    reading's ``negative_grad`` is about the sample, so a mean negative keeps its gradient
    unless the variant itself detaches it)."""
    opts = {**dict(r.policy), **dict(r.negative)}
    if dict(extra).get("negative") == "mean":
        opts.pop("negative_grad", None)
    return _opt(**{**opts, **dict(extra)})


def _reading_methods(r: Reading, beta: float, lams: tuple[float, ...] = (1.0, 0.0)) -> list:
    """(label, algo, hparams, options) of BC and POIL (each lambda) under a reading."""
    return [
        ("BC", "bc", _hp(**dict(r.hparams)), _opt(**dict(r.policy))),
        *((f"POIL λ={lam:g}", "poil", _hp(beta=beta, lam=lam, **dict(r.hparams)),
           _poil_options(r)) for lam in lams),
    ]  # fmt: skip


def _reading_cells(r: Reading) -> list[Cell]:
    """BC and POIL (lambda 0 and 1) on traj 1 of the reading's MuJoCo data (beta 0.2) and on
    door and pen from 5000 demonstrations (beta 1, with Table 3's ablations)."""
    base = {"experiment": "readings", "head": r.head}
    cells = [
        Cell(**base, method=with_head(m, r.name), algo=a, task=task, data=spec, traj=1,
             hparams=hp, options=opt)
        for task, spec in r.mujoco
        for m, a, hp, opt in _reading_methods(r, 0.2)
    ]  # fmt: skip
    if r.adroit:
        adroit = _reading_methods(r, 1.0) + [
            (m, "poil", _hp(beta=1.0, lam=0.0, **dict(r.hparams)), _poil_options(r, o))
            for m, o in READING_VARIANTS
        ]
        cells += [
            Cell(**base, method=with_head(m, r.name), algo=a, task=task, data=ADROIT[task],
                 demos=5000, hparams=hp, options=opt)
            for task in ("door", "pen")
            for m, a, hp, opt in adroit
        ]  # fmt: skip
    return cells


def _readings() -> Experiment:
    """The issue's readings study: each plausible implementation of the paper's unstated
    choices, BC beside POIL under the same reading (the cells are in the order the queue runs
    them: readings first to last)."""
    cells = tuple(c for r in READINGS for c in _reading_cells(r))
    notes = tuple(f"{r.name}: {r.summary}." for r in READINGS)
    return Experiment(
        "readings",
        "4.1, 4.3.1",
        "Readings of the paper's unstated choices: BC and POIL under each",
        cells,
        "reading",
        notes,
        comparisons=tuple(
            (with_head("POIL λ=0", r.name), with_head("BC", r.name)) for r in READINGS
        ),
        paper_numbers=("table1", "table2", "table3"),
    )


READING_BY_NAME = {r.name: r for r in READINGS}
CHOSEN_READING = "H1ε"
"""The reading nearest the paper's pattern in the reduced screen (``results/readings/reduced``,
docs/REPORT.md): H1 (tanh head, detached negative) was chosen first, for the highest P(POIL
lambda=0 > BC) and the only 'w/o both' that collapses on door and pen; its full-scale door runs
then failed for BC and POIL alike, which H1ε (the same with actions clamped to +-0.999 before
atanh) mends while keeping the collapse. The ``*_reading`` experiments run it at full scale;
H1's runs are ``*_reading_h1``."""


def _table1_reading(
    name: str = "table1_reading",
    reading: str = CHOSEN_READING,
    tasks: tuple[str, ...] = tuple(MUJOCO),
    note: str = "the readings study's choice",
) -> Experiment:
    """Table 1's slices (traj 1 of every task first) of ``tasks`` under a reading (by default
    the chosen one, on all nine), BC beside POIL."""
    r = READING_BY_NAME[reading]
    data = dict(r.mujoco)
    cells = tuple(
        Cell(name, with_head(m, r.name), a, task, data[task], traj=traj,
             hparams=hp, options=opt, head=r.head)
        for traj in (1, 2, 3)
        for task in tasks
        for m, a, hp, opt in _reading_methods(r, 0.2)
    )  # fmt: skip
    return Experiment(
        name,
        "4.1",
        f"Single demonstration, MuJoCo (beta 0.2), under reading {r.name}",
        cells,
        notes=(f"{r.name}: {r.summary} ({note}).",),
        reference=with_head("POIL λ=0", r.name),
        comparisons=tuple(
            (with_head(m, r.name), with_head("BC", r.name)) for m in ("POIL λ=0", "POIL λ=1")
        ),
        paper_numbers="table1",
    )


def _table1_preferences_reading(reading: str = CHOSEN_READING) -> Experiment:
    """``table1_prefs`` under a reading (by default the chosen one): every loss on the
    reading's head with its policy options, each policy-sampled negative as the reading draws
    POIL's (DPO's reference is its own BC pretraining, so under the reading too); BC and POIL
    on traj 1 are the readings study's groups."""
    r = READING_BY_NAME[reading]
    methods = _reading_methods(r, 0.2) + [
        *((m, a, _hp(**dict(hp), **dict(r.hparams)), _poil_options(r))
          for m, a, hp in PREFERENCE_METHODS),
        ("BC + entropy", "bc_ent", _hp(**dict(r.hparams)), _opt(**dict(r.policy))),
    ]  # fmt: skip
    data = dict(r.mujoco)
    cells = tuple(
        Cell("table1_prefs_reading", with_head(m, r.name), a, task, data[task], traj=traj,
             hparams=hp, options=opt, head=r.head)
        for task in MUJOCO
        for traj in (1, 2, 3)
        for m, a, hp, opt in methods
    )  # fmt: skip
    return Experiment(
        "table1_prefs_reading",
        "4.1",
        f"Preference losses and BC + entropy on Table 1's setting, under reading {r.name}",
        cells,
        notes=(f"Beyond the paper. {r.name}: {r.summary} (the readings study's choice).",),
        reference=with_head("POIL λ=0", r.name),
        comparisons=tuple(
            (with_head(m, r.name), with_head("BC", r.name))
            for m in ("POIL λ=0", *(m for m, _, _ in PREFERENCE_METHODS), "BC + entropy")
        ),
        paper_numbers="table1",
    )


def _table3_reading(
    name: str = "table3_reading",
    reading: str = CHOSEN_READING,
    note: str = "the readings study's choice",
) -> Experiment:
    """Table 3's five columns on its four tasks under a reading (by default the chosen one)."""
    r = READING_BY_NAME[reading]
    variants = _reading_methods(r, 1.0, lams=(0.0,)) + [
        (m, "poil", _hp(beta=1.0, lam=0.0, **dict(r.hparams)), _poil_options(r, o))
        for m, o in READING_VARIANTS
    ]
    variants = [(m.replace("POIL λ=0", "POIL"), a, hp, o) for m, a, hp, o in variants]
    cells = tuple(
        Cell(name, with_head(m, r.name), a, task, ADROIT[task], demos=5000,
             hparams=hp, options=o, head=r.head)
        for task in ("door", "pen", "hammer", "relocate")
        for m, a, hp, o in variants
    )  # fmt: skip
    return Experiment(
        name,
        "4.3.1",
        f"Component analysis on Adroit (POIL λ=0, beta 1), under reading {r.name}",
        cells,
        "task",
        (f"{r.name}: {r.summary} ({note}).",),
        reference=with_head("POIL", r.name),
        comparisons=((with_head("POIL", r.name), with_head("BC", r.name)),),
        paper_numbers="table3",
    )


MEAN_DETACHED_VARIANTS = (
    ("POIL w/o stochastic, μ detached", _opt(negative="mean", negative_grad="detach")),
    ("POIL w/o both, μ detached", _opt(negative="mean", negative_grad="detach", sigmoid=False)),
)
"""Table 3's two mean-negative rows with the mean under stop-gradient (beyond the paper: code
that computes the negative the way it evaluates the policy, under ``torch.no_grad()``)."""


def _table3_negative() -> Experiment:
    """Whether the mean negative of 'w/o stochastic' and 'w/o both' carries a gradient, under
    the chosen reading on door and pen: Table 3's columns beside the two rows again with the
    mean detached. Only the detached rows are new programs at full scale (the rest are
    table3_reading's groups); at reduced scale POIL is new too (the screen trains its λ 0 and
    1 as one program), BC and the other rows are the screen's."""
    r = READING_BY_NAME[CHOSEN_READING]
    base = {c.method: c for c in _table3_reading().cells if c.task == "door"}
    poil = _hp(beta=1.0, lam=0.0, **dict(r.hparams))
    detached = [(m, "poil", poil, _poil_options(r, o)) for m, o in MEAN_DETACHED_VARIANTS]
    methods = [(c.method, c.algo, c.hparams, c.options) for c in base.values()]
    methods += [(with_head(m, r.name), a, hp, o) for m, a, hp, o in detached]
    cells = tuple(
        Cell("table3_negative", m, a, task, ADROIT[task], demos=5000, hparams=hp, options=o,
             head=r.head)
        for task in ("door", "pen")
        for m, a, hp, o in methods
    )  # fmt: skip
    return Experiment(
        "table3_negative",
        "4.3.1",
        f"Table 3's mean negative with and without its gradient (door, pen), reading {r.name}",
        cells,
        "task",
        (f"{r.name}: {r.summary} (the readings study's choice).",
         "The 'μ detached' rows (the mean negative under stop-gradient) are beyond the paper."),
        reference=with_head("POIL", r.name),
        comparisons=tuple((with_head(m, r.name), with_head(m.split(",")[0], r.name))
                          for m, _ in MEAN_DETACHED_VARIANTS),
        paper_numbers="table3",
    )  # fmt: skip


STOPPED_NEGATIVE = "POIL λ=0, negative stopped"
"""POIL λ=0 with log pi(a|s) of the negative under stop-gradient (beyond the paper): BC weighted
per pair by beta sigma(-beta m), with nothing pushing the negative down."""


def _table1_mechanism() -> Experiment:
    """Why POIL beats BC under H1 (docs/REPORT.md, "Table 1 under H1"): Table 1 under H1 with a
    fourth column, POIL λ=0 whose negative gives no gradient. If it scores as POIL λ=0 does,
    POIL's gain over BC there is its weighting of the pairs (it discounts the states whose expert
    components the clamp sets), not its negative; if as BC, the negative is. The other three
    columns are ``table1_reading_h1``'s groups."""
    r = READING_BY_NAME["H1"]
    base = _table1_reading("table1_mechanism", "H1").cells
    poil0 = with_head("POIL λ=0", r.name)
    opts = _poil_options(r, _opt(negative_grad="stop"))
    stopped = tuple(
        dataclasses.replace(c, method=with_head(STOPPED_NEGATIVE, r.name), options=opts)
        for c in base if c.method == poil0
    )  # fmt: skip
    return Experiment(
        "table1_mechanism",
        "4.1",
        "Single demonstration, MuJoCo (beta 0.2), under H1: POIL λ=0 with its negative stopped",
        base + stopped,
        notes=(f"{r.name}: {r.summary}.",
               f"{STOPPED_NEGATIVE}: log π(a|s) of the negative under stop-gradient (beyond "
               "the paper): BC weighted per pair by β σ(−β m), m the margin."),
        reference=with_head(STOPPED_NEGATIVE, r.name),
        comparisons=((with_head(STOPPED_NEGATIVE, r.name), poil0),
                     (with_head(STOPPED_NEGATIVE, r.name), with_head("BC", r.name)),
                     (poil0, with_head("BC", r.name))),
        paper_numbers="table1",
    )  # fmt: skip


def _table4_reading() -> Experiment:
    """Table 4 (door, pen over the number of demonstrations) under the chosen reading: POIL and
    BC under it, MCNN+MLP as the paper ran it (its own defaults)."""
    r = READING_BY_NAME[CHOSEN_READING]
    poil = ("POIL", "poil", _hp(beta=1.0, lam=0.0, **dict(r.hparams)), _poil_options(r), r.head)
    mcnn = ("MCNN+MLP", "mcnn", _hp(), _opt(), "gauss")
    bc = ("BC", "bc", _hp(**dict(r.hparams)), _opt(**dict(r.policy)), r.head)
    cells = tuple(
        Cell("table4_reading", m if a == "mcnn" else with_head(m, r.name), a, task, ADROIT[task],
             demos=n, hparams=hp, options=o, head=head)
        for task in ("door", "pen")
        for n in (100, 500, 1000, 2000, 4000, 5000)
        for m, a, hp, o, head in (poil, mcnn, bc)
    )  # fmt: skip
    return Experiment(
        "table4_reading",
        "4.3.3",
        f"Number of demonstrations (door, pen), POIL and BC under reading {r.name}",
        cells,
        "task_demos",
        (f"{r.name}: {r.summary} (the readings study's choice); BC is beyond the paper.",),
        comparisons=((with_head("POIL", r.name), "MCNN+MLP"),
                     (with_head("POIL", r.name), with_head("BC", r.name))),
        paper_numbers="table4",
    )  # fmt: skip


def _figure2_reading() -> Experiment:
    """Figure 2's beta x lambda grid (traj 1) under the chosen reading."""
    r = READING_BY_NAME[CHOSEN_READING]
    cells = tuple(
        Cell("fig2_reading", with_head(f"β={b} λ={lam}", r.name), "poil", task, MUJOCO[task],
             traj=1, hparams=_hp(beta=b, lam=lam, **dict(r.hparams)), options=_poil_options(r),
             head=r.head, split=("beta",))
        for task in MUJOCO
        for b in (0.1, 0.2, 0.5, 0.8, 1.0)
        for lam in (0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 3.0)
    )  # fmt: skip
    return Experiment(
        "fig2_reading",
        "4.3.2",
        f"POIL over beta x lambda (traj 1), under reading {r.name}",
        cells,
        "beta_lambda",
        (f"{r.name}: {r.summary} (the readings study's choice).",),
        paper_numbers="fig2",
    )


EXPERIMENTS: dict[str, Experiment] = {
    e.name: e
    for e in (
        _table1(),
        _table2(),
        _table3(),
        _table4(),
        _figure2(),
        _table1_heads(),
        _table1_preferences(),
        _table1_preferences_reading(),
        _table1_tqc(),
        _readings(),
        _table1_reading(),
        _table3_reading(),
        # H1, the screen's first choice, at full scale: Table 1 complete and Table 3 begun
        # before H1ε was screened; kept under their own names.
        _table1_reading("table1_reading_h1", "H1", note="the screen's choice before H1ε"),
        _table3_reading("table3_reading_h1", "H1", note="the screen's choice before H1ε"),
        _table4_reading(),
        _figure2_reading(),
        _table3_negative(),
        _table1_mechanism(),
    )
}


class UnknownExperimentError(ValueError):
    pass


def get_experiment(name: str) -> Experiment:
    if name not in EXPERIMENTS:
        raise UnknownExperimentError(
            f"unknown experiment {name!r}: expected one of {sorted(EXPERIMENTS)}"
        )
    return EXPERIMENTS[name]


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
