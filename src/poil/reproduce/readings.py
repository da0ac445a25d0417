"""The readings of what the paper leaves unstated (policy head, negative, optimiser,
demonstrations), the study that screens them, and the experiments run under the chosen one
(docs/REPORT.md, "Readings")."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from poil.reproduce.model import Cell, DataSpec, Experiment, hp_items, opt_items, with_head
from poil.reproduce.paper_experiments import ADROIT, MUJOCO, MUJOCO_TQC, PREFERENCE_METHODS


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


_TANH_DETACH = {"head": "tanh", "negative": opt_items(negative_grad="detach")}


_V4 = tuple((f"{t}-v4", dataclasses.replace(MUJOCO[t], task=f"{t}-v4")) for t in MUJOCO)


READINGS = (
    Reading("R0", "gauss head, reparameterised negative (poil's default)"),
    Reading("H1", "tanh head, detached negative (PyTorch's dist.sample())", **_TANH_DETACH),
    # Added: H1's known failure is the expert actions at exactly +-1 (log pi(a_E|s) then set by
    # tanh_eps); the TQC experts' tanh outputs never reach the bounds, so H1 on them tests the
    # tanh reading without that failure.
    Reading("H1+H2", "H1 on the TQC experts' demonstrations", mujoco=_TQC, adroit=False,
            **_TANH_DETACH),
    Reading("H1′", "H1 with a state-independent log-std vector", policy=opt_items(log_std="vector"),
            **_TANH_DETACH),
    Reading("H5", "Adam's default learning rate 1e-3", hparams=hp_items(lr=1e-3)),
    Reading("H2", "demonstrations of the TQC experts (no action at +-1)", mujoco=_TQC,
            adroit=False),
    Reading("H3", "stochastic demonstrations: the GAIL-era experts' sampled actions, clipped",
            mujoco=tuple((t, _berkeley(t, "sample")) for t in MUJOCO), adroit=False),
    Reading("H4", "the v4 model files: data, training and evaluation on *-v4",
            mujoco=_V4, adroit=False),
    # Added after the screen (docs/REPORT.md, "Readings"): H1's ordering with H4's levels.
    Reading("H1+H4", "H1 on the v4 model files", mujoco=_V4, adroit=False, **_TANH_DETACH),
    # Added after H1's full-scale door runs failed on the demonstrations' actions at +-1
    # (docs/REPORT.md); PyTorch code that scores given actions under a tanh policy commonly
    # clamps them to +-0.999 before atanh.
    Reading("H1ε", "H1 with actions clamped to ±0.999 before atanh (tanh_eps 1e-3)",
            policy=opt_items(tanh_eps=1e-3), **_TANH_DETACH),
    # Added after H1ε's full-scale Table 1 (docs/REPORT.md, "Table 1 under H1ε"): Walker2d
    # only, the one task whose v4 files changed the numbers.
    Reading("H1ε+H4", "H1ε on Walker2d-v4", mujoco=_V4[2:], adroit=False,
            policy=opt_items(tanh_eps=1e-3), **_TANH_DETACH),
    # Added after the Walker2d probe (docs/REPORT.md, "Table 1 under H1ε"): a ±0.99 clamp
    # matched the paper's BC there; one slice, so screened on the five.
    Reading("H1ε0.01", "H1 with actions clamped to ±0.99 before atanh (tanh_eps 1e-2)",
            policy=opt_items(tanh_eps=1e-2), **_TANH_DETACH),
)  # fmt: skip


READING_VARIANTS = (
    ("POIL w/o sigmoid", opt_items(sigmoid=False)),
    ("POIL w/o stochastic", opt_items(negative="mean")),
    ("POIL w/o both", opt_items(negative="mean", sigmoid=False)),
)
"""Table 3's ablations, run on door and pen under every reading that applies to Adroit."""


def _poil_options(r: Reading, extra: tuple = ()) -> tuple:
    """POIL's options under a reading: its policy, its negative, then the variant's own (the
    reading's ``negative_grad`` is about the sample, so a mean negative keeps its gradient
    unless the variant itself detaches it)."""
    opts = {**dict(r.policy), **dict(r.negative)}
    if dict(extra).get("negative") == "mean":
        opts.pop("negative_grad", None)
    return opt_items(**{**opts, **dict(extra)})


def _reading_methods(r: Reading, beta: float, lams: tuple[float, ...] = (1.0, 0.0)) -> list:
    """(label, algo, hparams, options) of BC and POIL (each lambda) under a reading."""
    return [
        ("BC", "bc", hp_items(**dict(r.hparams)), opt_items(**dict(r.policy))),
        *((f"POIL λ={lam:g}", "poil", hp_items(beta=beta, lam=lam, **dict(r.hparams)),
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
            (m, "poil", hp_items(beta=1.0, lam=0.0, **dict(r.hparams)), _poil_options(r, o))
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
    title = f"Single demonstration, MuJoCo (beta 0.2), under reading {r.name}"
    note = f"{r.name}: {r.summary} ({note})."
    return _table1_setting(name, title, r, cells, note, ("POIL λ=0", "POIL λ=1"))


def _table1_setting(
    name: str, title: str, r: Reading, cells: tuple, note: str, against_bc: tuple[str, ...]
) -> Experiment:
    """An experiment on Table 1's setting under reading ``r``: POIL λ=0 the reference, each of
    ``against_bc`` compared with BC on the reading's head."""
    return Experiment(
        name,
        "4.1",
        title,
        cells,
        notes=(note,),
        reference=with_head("POIL λ=0", r.name),
        comparisons=tuple((with_head(m, r.name), with_head("BC", r.name)) for m in against_bc),
        paper_numbers="table1",
    )


def _table1_preferences_reading(reading: str = CHOSEN_READING) -> Experiment:
    """``table1_prefs`` under a reading (by default the chosen one): every loss on the
    reading's head with its policy options, each policy-sampled negative as the reading draws
    POIL's (DPO's reference is its own BC pretraining, so under the reading too); BC and POIL
    on traj 1 are the readings study's groups."""
    r = READING_BY_NAME[reading]
    methods = _reading_methods(r, 0.2) + [
        *((m, a, hp_items(**dict(hp), **dict(r.hparams)), _poil_options(r))
          for m, a, hp in PREFERENCE_METHODS),
        ("BC + entropy", "bc_ent", hp_items(**dict(r.hparams)), opt_items(**dict(r.policy))),
    ]  # fmt: skip
    data = dict(r.mujoco)
    cells = tuple(
        Cell("table1_prefs_reading", with_head(m, r.name), a, task, data[task], traj=traj,
             hparams=hp, options=opt, head=r.head)
        for task in MUJOCO
        for traj in (1, 2, 3)
        for m, a, hp, opt in methods
    )  # fmt: skip
    title = f"Preference losses and BC + entropy on Table 1's setting, under reading {r.name}"
    note = f"Beyond the paper. {r.name}: {r.summary} (the readings study's choice)."
    losses = ("POIL λ=0", *(m for m, _, _ in PREFERENCE_METHODS), "BC + entropy")
    return _table1_setting("table1_prefs_reading", title, r, cells, note, losses)


def _table3_reading(
    name: str = "table3_reading",
    reading: str = CHOSEN_READING,
    note: str = "the readings study's choice",
) -> Experiment:
    """Table 3's five columns on its four tasks under a reading (by default the chosen one)."""
    r = READING_BY_NAME[reading]
    variants = _reading_methods(r, 1.0, lams=(0.0,)) + [
        (m, "poil", hp_items(beta=1.0, lam=0.0, **dict(r.hparams)), _poil_options(r, o))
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
    ("POIL w/o stochastic, μ detached", opt_items(negative="mean", negative_grad="detach")),
    (
        "POIL w/o both, μ detached",
        opt_items(negative="mean", negative_grad="detach", sigmoid=False),
    ),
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
    poil = hp_items(beta=1.0, lam=0.0, **dict(r.hparams))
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
    opts = _poil_options(r, opt_items(negative_grad="stop"))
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
    poil = (
        "POIL",
        "poil",
        hp_items(beta=1.0, lam=0.0, **dict(r.hparams)),
        _poil_options(r),
        r.head,
    )
    mcnn = ("MCNN+MLP", "mcnn", hp_items(), opt_items(), "gauss")
    bc = ("BC", "bc", hp_items(**dict(r.hparams)), opt_items(**dict(r.policy)), r.head)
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
             traj=1, hparams=hp_items(beta=b, lam=lam, **dict(r.hparams)), options=_poil_options(r),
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


def experiments() -> tuple[Experiment, ...]:
    """The readings study, then the experiments under a reading (by default the chosen one)."""
    return (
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
        _table1_preferences_reading(),
    )
