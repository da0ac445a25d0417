"""The paper's experiments as data (Tables 1-4, Figure 2) and their beyond-the-paper twins
on the default reading (both policy heads, the preference losses, the TQC experts' data).
Sections cited are the paper's (``../shared/paper/poil-paper.md``)."""

from __future__ import annotations

from typing import Any

from poil.reproduce.model import (
    Cell,
    DataSpec,
    Experiment,
    head_comparisons,
    hp_items,
    opt_items,
    with_head,
)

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
    ("BC", "bc", hp_items(), opt_items()),
    ("IQ-Learn", "iq_learn", hp_items(), opt_items()),
    ("MCNN", "mcnn", hp_items(), opt_items()),
    ("O-DICE", "odice", hp_items(), opt_items()),
    ("POIL λ=1", "poil", hp_items(beta=0.2, lam=1.0), opt_items()),
    ("POIL λ=0", "poil", hp_items(beta=0.2, lam=0.0), opt_items()),
)


def _single_demo_cells(
    experiment: str,
    methods: Any,
    data: dict[str, DataSpec] = MUJOCO,
    heads: tuple[str, ...] | None = None,
) -> tuple[Cell, ...]:
    """Table 1's matrix: every task of ``data`` x traj 1-3 x method, and x head when ``heads``
    is given (the column then names the head)."""
    return tuple(
        Cell(
            experiment,
            m if heads is None else with_head(m, head),
            algo,
            task,
            spec,
            traj=traj,
            hparams=hp,
            options=opt,
            head=head,
        )
        for task, spec in data.items()
        for traj in (1, 2, 3)
        for m, algo, hp, opt in methods
        for head in heads or ("gauss",)
    )


def _table1() -> Experiment:
    cells = _single_demo_cells("table1", TABLE1_METHODS)
    title = "Single demonstration, MuJoCo (beta 0.2)"
    return Experiment("table1", "4.1", title, cells, reference="POIL λ=0")


def _table2() -> Experiment:
    methods = [(m, a, hp, o) for m, a, hp, o in TABLE1_METHODS if a != "poil"]
    methods += [
        ("POIL λ=1", "poil", hp_items(beta=1.0, lam=1.0), opt_items()),
        ("POIL λ=0", "poil", hp_items(beta=1.0, lam=0.0), opt_items()),
        # The paper does not say whether gradients flow through the sampled negative; on
        # Adroit (beta 1, 24-30 action dimensions) that choice decides whether POIL learns.
        ("POIL λ=0 detach", "poil", hp_items(beta=1.0, lam=0.0), opt_items(negative_grad="detach")),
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
        ("BC", "bc", hp_items(), opt_items()),
        ("POIL", "poil", hp_items(beta=1.0, lam=0.0), opt_items()),
        ("POIL w/o sigmoid", "poil", hp_items(beta=1.0, lam=0.0), opt_items(sigmoid=False)),
        ("POIL w/o stochastic", "poil", hp_items(beta=1.0, lam=0.0), opt_items(negative="mean")),
        (
            "POIL w/o both",
            "poil",
            hp_items(beta=1.0, lam=0.0),
            opt_items(negative="mean", sigmoid=False),
        ),
        ("POIL detach", "poil", hp_items(beta=1.0, lam=0.0), opt_items(negative_grad="detach")),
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
    poil = hp_items(beta=1.0, lam=0.0)
    methods = (
        ("MCNN+MLP", "mcnn", hp_items(), opt_items()),
        ("POIL", "poil", poil, opt_items()),
        ("POIL detach", "poil", poil, opt_items(negative_grad="detach")),  # as in Table 2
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
            hparams=hp_items(beta=b, lam=lam),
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
    ("SimPO", "simpo", hp_items()),
    ("SLiC-HF", "slic_hf", hp_items()),
    ("RRHF", "rrhf", hp_items()),
    ("ORPO", "orpo", hp_items()),
    ("DPO (BC reference)", "dpo", hp_items(beta=0.2)),
)
"""Beyond the paper: the reference-free preference losses of the paper's first version and DPO
with a frozen BC reference (label, algorithm, hyper-parameters). DPO takes POIL's beta (0.2);
the others keep their own defaults (their beta scales another quantity: poil.algos.preference)."""


def _table1_preferences() -> Experiment:
    """Beyond the paper: the preference losses (``PREFERENCE_METHODS``) and BC with an entropy
    bonus on Table 1's setting, beside Table 1's BC and POIL."""
    methods = [m for m in TABLE1_METHODS if m[1] in ("bc", "poil")] + [
        *((m, a, hp, opt_items()) for m, a, hp in PREFERENCE_METHODS),
        ("BC + entropy", "bc_ent", hp_items(), opt_items()),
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


def experiments() -> tuple[Experiment, ...]:
    """The paper's experiments, then their twins on the default reading."""
    return (
        _table1(),
        _table2(),
        _table3(),
        _table4(),
        _figure2(),
        _table1_heads(),
        _table1_preferences(),
        _table1_tqc(),
    )
