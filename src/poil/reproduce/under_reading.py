"""The paper's experiments, and the follow-ups that explain them, run under a reading of
:mod:`~poil.reproduce.readings` (by default the chosen one: docs/REPORT.md, "Readings")."""

from __future__ import annotations

import dataclasses

from poil.reproduce.model import Cell, Experiment, hp_items, opt_items, with_head
from poil.reproduce.paper_experiments import ADROIT, MUJOCO, PREFERENCE_METHODS
from poil.reproduce.readings import (
    CHOSEN_READING,
    READING_BY_NAME,
    READING_VARIANTS,
    Reading,
    poil_options,
    reading_methods,
)


def _table1_reading(
    name: str = "table1_reading",
    reading: str = CHOSEN_READING,
    tasks: tuple[str, ...] = tuple(MUJOCO),
    note: str = "the readings study's choice",
) -> Experiment:
    """Table 1's slices (traj 1 of every task first) of ``tasks`` under a reading (by default
    the chosen one, on all nine), BC beside POIL."""
    r = READING_BY_NAME[reading]
    slices = [(task, traj) for traj in (1, 2, 3) for task in tasks]
    cells = _reading_cells(name, r, reading_methods(r, 0.2), slices)
    title = f"Single demonstration, MuJoCo (beta 0.2), under reading {r.name}"
    note = f"{r.name}: {r.summary} ({note})."
    return _table1_setting(name, title, r, cells, note, ("POIL λ=0", "POIL λ=1"))


def _table1_init() -> Experiment:
    """Whether the policy network's initialisation decides Table 1 (beyond the paper): BC and
    POIL λ=0 on every slice under R0 (flax's init) and I1 (PyTorch's), slice by slice, so that
    a stopped queue leaves pairs."""
    pair = (READING_BY_NAME["R0"], READING_BY_NAME["I1"])
    cells = tuple(
        cell
        for traj in (1, 2, 3)
        for task in MUJOCO
        for r in pair
        for cell in _reading_cells(
            "table1_init", r, reading_methods(r, 0.2, (0.0,)), [(task, traj)]
        )
    )
    flax, torch = (r.name for r in pair)
    return Experiment(
        "table1_init",
        "4.1",
        "Single demonstration, MuJoCo (beta 0.2): the policy network's initialisation",
        cells,
        notes=tuple(f"{r.name}: {r.summary}." for r in pair)
        + ("Beyond the paper: whether the initialisation moves Table 1's BC against POIL λ=0.",),
        reference=with_head("POIL λ=0", torch),
        comparisons=(
            (with_head("POIL λ=0", torch), with_head("BC", torch)),
            (with_head("POIL λ=0", flax), with_head("BC", flax)),
            (with_head("BC", torch), with_head("BC", flax)),
            (with_head("POIL λ=0", torch), with_head("POIL λ=0", flax)),
        ),
        paper_numbers="table1",
    )


def _reading_cells(
    name: str, r: Reading, methods: list, slices: list[tuple[str, int]]
) -> tuple[Cell, ...]:
    """Each of ``methods`` (name, algorithm, hyper-parameters, options) on each (task, traj)
    of ``slices``, in that order, on the reading's data and head."""
    data = dict(r.mujoco)
    return tuple(
        Cell(
            name,
            with_head(m, r.name),
            a,
            task,
            data[task],
            traj=traj,
            hparams=hp,
            options=opt,
            head=r.head,
        )
        for task, traj in slices
        for m, a, hp, opt in methods
    )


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
    methods = reading_methods(r, 0.2) + [
        *(
            (m, a, hp_items(**dict(hp), **dict(r.hparams)), poil_options(r))
            for m, a, hp in PREFERENCE_METHODS
        ),
        ("BC + entropy", "bc_ent", hp_items(**dict(r.hparams)), opt_items(**dict(r.policy))),
    ]
    slices = [(task, traj) for task in MUJOCO for traj in (1, 2, 3)]
    cells = _reading_cells("table1_prefs_reading", r, methods, slices)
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
    variants = reading_methods(r, 1.0, lams=(0.0,)) + [
        (m, "poil", hp_items(beta=1.0, lam=0.0, **dict(r.hparams)), poil_options(r, o))
        for m, o in READING_VARIANTS
    ]
    variants = [(m.replace("POIL λ=0", "POIL"), a, hp, o) for m, a, hp, o in variants]
    cells = tuple(
        Cell(
            name,
            with_head(m, r.name),
            a,
            task,
            ADROIT[task],
            demos=5000,
            hparams=hp,
            options=o,
            head=r.head,
        )
        for task in ("door", "pen", "hammer", "relocate")
        for m, a, hp, o in variants
    )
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
    detached = [(m, "poil", poil, poil_options(r, o)) for m, o in MEAN_DETACHED_VARIANTS]
    methods = [(c.method, c.algo, c.hparams, c.options) for c in base.values()]
    methods += [(with_head(m, r.name), a, hp, o) for m, a, hp, o in detached]
    cells = tuple(
        Cell(
            "table3_negative",
            m,
            a,
            task,
            ADROIT[task],
            demos=5000,
            hparams=hp,
            options=o,
            head=r.head,
        )
        for task in ("door", "pen")
        for m, a, hp, o in methods
    )
    return Experiment(
        "table3_negative",
        "4.3.1",
        f"Table 3's mean negative with and without its gradient (door, pen), reading {r.name}",
        cells,
        "task",
        (
            f"{r.name}: {r.summary} (the readings study's choice).",
            "The 'μ detached' rows (the mean negative under stop-gradient) are beyond the paper.",
        ),
        reference=with_head("POIL", r.name),
        comparisons=tuple(
            (with_head(m, r.name), with_head(m.split(",")[0], r.name))
            for m, _ in MEAN_DETACHED_VARIANTS
        ),
        paper_numbers="table3",
    )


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
    opts = poil_options(r, opt_items(negative_grad="stop"))
    stopped = tuple(
        dataclasses.replace(c, method=with_head(STOPPED_NEGATIVE, r.name), options=opts)
        for c in base
        if c.method == poil0
    )
    return Experiment(
        "table1_mechanism",
        "4.1",
        "Single demonstration, MuJoCo (beta 0.2), under H1: POIL λ=0 with its negative stopped",
        base + stopped,
        notes=(
            f"{r.name}: {r.summary}.",
            f"{STOPPED_NEGATIVE}: log π(a|s) of the negative under stop-gradient (beyond "
            "the paper): BC weighted per pair by β σ(−β m), m the margin.",
        ),
        reference=with_head(STOPPED_NEGATIVE, r.name),
        comparisons=(
            (with_head(STOPPED_NEGATIVE, r.name), poil0),
            (with_head(STOPPED_NEGATIVE, r.name), with_head("BC", r.name)),
            (poil0, with_head("BC", r.name)),
        ),
        paper_numbers="table1",
    )


def _table4_reading() -> Experiment:
    """Table 4 (door, pen over the number of demonstrations) under the chosen reading: POIL and
    BC under it, MCNN+MLP as the paper ran it (its own defaults)."""
    r = READING_BY_NAME[CHOSEN_READING]
    poil = (
        "POIL",
        "poil",
        hp_items(beta=1.0, lam=0.0, **dict(r.hparams)),
        poil_options(r),
        r.head,
    )
    mcnn = ("MCNN+MLP", "mcnn", hp_items(), opt_items(), "gauss")
    bc = ("BC", "bc", hp_items(**dict(r.hparams)), opt_items(**dict(r.policy)), r.head)
    cells = tuple(
        Cell(
            "table4_reading",
            m if a == "mcnn" else with_head(m, r.name),
            a,
            task,
            ADROIT[task],
            demos=n,
            hparams=hp,
            options=o,
            head=head,
        )
        for task in ("door", "pen")
        for n in (100, 500, 1000, 2000, 4000, 5000)
        for m, a, hp, o, head in (poil, mcnn, bc)
    )
    return Experiment(
        "table4_reading",
        "4.3.3",
        f"Number of demonstrations (door, pen), POIL and BC under reading {r.name}",
        cells,
        "task_demos",
        (f"{r.name}: {r.summary} (the readings study's choice); BC is beyond the paper.",),
        comparisons=(
            (with_head("POIL", r.name), "MCNN+MLP"),
            (with_head("POIL", r.name), with_head("BC", r.name)),
        ),
        paper_numbers="table4",
    )


def _figure2_reading() -> Experiment:
    """Figure 2's beta x lambda grid (traj 1) under the chosen reading."""
    r = READING_BY_NAME[CHOSEN_READING]
    cells = tuple(
        Cell(
            "fig2_reading",
            with_head(f"β={b} λ={lam}", r.name),
            "poil",
            task,
            MUJOCO[task],
            traj=1,
            hparams=hp_items(beta=b, lam=lam, **dict(r.hparams)),
            options=poil_options(r),
            head=r.head,
            split=("beta",),
        )
        for task in MUJOCO
        for b in (0.1, 0.2, 0.5, 0.8, 1.0)
        for lam in (0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 3.0)
    )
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
    """The experiments under a reading (by default the chosen one)."""
    return (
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
        _table1_init(),
    )
