"""The readings of what the paper leaves unstated (policy head, negative, optimiser,
demonstrations), the study that screens them and the reading it chose (docs/REPORT.md,
"Readings"); the experiments run under a reading are :mod:`~poil.reproduce.under_reading`'s."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from poil.reproduce.model import Cell, DataSpec, Experiment, hp_items, opt_items, with_head
from poil.reproduce.paper_experiments import ADROIT, MUJOCO, MUJOCO_TQC
from poil.validation import did_you_mean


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
    Reading(
        "H1+H2", "H1 on the TQC experts' demonstrations", mujoco=_TQC, adroit=False, **_TANH_DETACH
    ),
    Reading(
        "H1′",
        "H1 with a state-independent log-std vector",
        policy=opt_items(log_std="vector"),
        **_TANH_DETACH,
    ),
    Reading("H5", "Adam's default learning rate 1e-3", hparams=hp_items(lr=1e-3)),
    Reading(
        "H2", "demonstrations of the TQC experts (no action at +-1)", mujoco=_TQC, adroit=False
    ),
    Reading(
        "H3",
        "stochastic demonstrations: the GAIL-era experts' sampled actions, clipped",
        mujoco=tuple((t, _berkeley(t, "sample")) for t in MUJOCO),
        adroit=False,
    ),
    Reading(
        "H4", "the v4 model files: data, training and evaluation on *-v4", mujoco=_V4, adroit=False
    ),
    # Added after the screen (docs/REPORT.md, "Readings"): H1's ordering with H4's levels.
    Reading("H1+H4", "H1 on the v4 model files", mujoco=_V4, adroit=False, **_TANH_DETACH),
    # Added after H1's full-scale door runs failed on the demonstrations' actions at +-1
    # (docs/REPORT.md); PyTorch code that scores given actions under a tanh policy commonly
    # clamps them to +-0.999 before atanh.
    Reading(
        "H1ε",
        "H1 with actions clamped to ±0.999 before atanh (tanh_eps 1e-3)",
        policy=opt_items(tanh_eps=1e-3),
        **_TANH_DETACH,
    ),
    # Added after H1ε's full-scale Table 1 (docs/REPORT.md, "Table 1 under H1ε"): Walker2d
    # only, the one task whose v4 files changed the numbers.
    Reading(
        "H1ε+H4",
        "H1ε on Walker2d-v4",
        mujoco=_V4[2:],
        adroit=False,
        policy=opt_items(tanh_eps=1e-3),
        **_TANH_DETACH,
    ),
    # Added after the Walker2d probe (docs/REPORT.md, "Table 1 under H1ε"): a ±0.99 clamp
    # matched the paper's BC there; one slice, so screened on the five.
    Reading(
        "H1ε0.01",
        "H1 with actions clamped to ±0.99 before atanh (tanh_eps 1e-2)",
        policy=opt_items(tanh_eps=1e-2),
        **_TANH_DETACH,
    ),
)


NETWORK_READINGS = (
    # Added after a comparison with d3rlpy's BC (issue 65): from one demonstration its
    # PyTorch-initialised network did better than poil's flax-initialised one, and
    # re-initialising it the flax way brought it level. Not screened in the readings study:
    # its own experiment, table1_init, runs Table 1's setting under it beside R0.
    Reading(
        "I1",
        "PyTorch's nn.Linear initialisation of every method's policy network",
        policy=opt_items(init="torch"),
    ),
)
"""Readings of the policy network itself, outside the readings study."""


READING_VARIANTS = (
    ("POIL w/o sigmoid", opt_items(sigmoid=False)),
    ("POIL w/o stochastic", opt_items(negative="mean")),
    ("POIL w/o both", opt_items(negative="mean", sigmoid=False)),
)
"""Table 3's ablations, run on door and pen under every reading that applies to Adroit."""


def poil_options(r: Reading, extra: tuple = ()) -> tuple:
    """POIL's options under a reading: its policy, its negative, then the variant's own (the
    reading's ``negative_grad`` is about the sample, so a mean negative keeps its gradient
    unless the variant itself detaches it)."""
    opts = {**dict(r.policy), **dict(r.negative)}
    if dict(extra).get("negative") == "mean":
        opts.pop("negative_grad", None)
    return opt_items(**{**opts, **dict(extra)})


def reading_methods(r: Reading, beta: float, lams: tuple[float, ...] = (1.0, 0.0)) -> list:
    """(label, algo, hparams, options) of BC and POIL (each lambda) under a reading."""
    return [
        ("BC", "bc", hp_items(**dict(r.hparams)), opt_items(**dict(r.policy))),
        *(
            (
                f"POIL λ={lam:g}",
                "poil",
                hp_items(beta=beta, lam=lam, **dict(r.hparams)),
                poil_options(r),
            )
            for lam in lams
        ),
    ]


def _reading_cells(r: Reading) -> list[Cell]:
    """BC and POIL (lambda 0 and 1) on traj 1 of the reading's MuJoCo data (beta 0.2) and on
    door and pen from 5000 demonstrations (beta 1, with Table 3's ablations)."""
    base = {"experiment": "readings", "head": r.head}
    cells = [
        Cell(
            **base,
            method=with_head(m, r.name),
            algo=a,
            task=task,
            data=spec,
            traj=1,
            hparams=hp,
            options=opt,
        )
        for task, spec in r.mujoco
        for m, a, hp, opt in reading_methods(r, 0.2)
    ]
    if r.adroit:
        adroit = reading_methods(r, 1.0) + [
            (m, "poil", hp_items(beta=1.0, lam=0.0, **dict(r.hparams)), poil_options(r, o))
            for m, o in READING_VARIANTS
        ]
        cells += [
            Cell(
                **base,
                method=with_head(m, r.name),
                algo=a,
                task=task,
                data=ADROIT[task],
                demos=5000,
                hparams=hp,
                options=opt,
            )
            for task in ("door", "pen")
            for m, a, hp, opt in adroit
        ]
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


READING_BY_NAME = {r.name: r for r in READINGS + NETWORK_READINGS}


ASCII_READING_NAMES = {
    r.name.replace("ε", e).replace("′", q): r.name
    for r in READINGS + NETWORK_READINGS
    for e in ("e", "eps")
    for q in ("'", "p")
    if r.name.isascii() is False
}
"""Names typed without ε or ′: ``H1eps`` and ``H1e`` are H1ε, ``H1'`` and ``H1p`` H1′."""


def reading_fields(name: str, option_names: tuple[str, ...]) -> dict[str, Any]:
    """The ``TrainConfig`` fields a reading stands for, for an algorithm whose options are
    ``option_names`` (``poil train --reading NAME``): the head, the policy's options, the
    negative's (an algorithm with a sampled negative only) and the hyper-parameters, as the
    readings study sets them (``poil_options``). A reading of the demonstrations sets none:
    refused."""
    name = ASCII_READING_NAMES.get(name, name)
    if name not in READING_BY_NAME:
        raise ValueError(
            f"--reading {name}: unknown reading{did_you_mean(name, READING_BY_NAME)}: expected "
            f"one of {', '.join(r.name for r in READING_BY_NAME.values() if _trains(r))}"
        )
    r = READING_BY_NAME[name]
    if not _trains(r):
        raise ValueError(
            f"--reading {name}: a reading of the demonstrations ({r.summary}): give its data "
            "as --dataset (`poil reproduce readings` collects it); it sets no training field"
        )
    negative = dict(r.negative) if "negative_grad" in option_names else {}
    return {
        "head": r.head,
        **dict(r.policy),
        **negative,
        **{k: (v,) for k, v in r.hparams},
    }


def _trains(r: Reading) -> bool:
    """Whether a reading is about training (not the demonstrations: those change the data)."""
    return r.mujoco == tuple(MUJOCO.items()) and r.adroit


CHOSEN_READING = "H1ε"
"""The reading nearest the paper's pattern in the reduced screen (``results/readings/reduced``,
docs/REPORT.md): H1 (tanh head, detached negative) was chosen first, for the highest P(POIL
lambda=0 > BC) and the only 'w/o both' that collapses on door and pen; its full-scale door runs
then failed for BC and POIL alike, which H1ε (the same with actions clamped to +-0.999 before
atanh) mends while keeping the collapse. The ``*_reading`` experiments run it at full scale;
H1's runs are ``*_reading_h1``."""


def experiments() -> tuple[Experiment, ...]:
    """The readings study."""
    return (_readings(),)
