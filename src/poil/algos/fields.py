"""Each algorithm's own command-line fields: its hyper-parameters (traced: several values train
as members of one program) and its options (static), with the names that say what they are
(``--bc-weight``, ``--distance-scale``), their defaults and their meaning. ``poil train NAME``
is built from them; ``TrainConfig`` stores them under their field names, shared between
algorithms (``lam`` is POIL's BC weight and MCNN's distance scale). Plain data, no JAX, so that
``poil train NAME --help`` answers at once; ``tests/test_algorithms.py`` holds it to the
registry (the same hyper-parameters with the same defaults, options the algorithm has)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

Negative = Literal["sample", "mean"]
"""The dispreferred action of a preference pair: a policy sample or the policy's mean."""
NegativeGrad = Literal["reparam", "detach", "stop"]
"""Gradients through the negative: the reparameterised sample's path ('reparam'), none through
the sample ('detach', PyTorch's ``dist.sample()``), none through its log-probability ('stop')."""


@dataclass(frozen=True)
class Field:
    name: str
    """The ``TrainConfig`` field (and the algorithm's ``Hparams`` / ``Config`` attribute)."""
    flag: str
    """The command-line name (``--`` and dashes added)."""
    default: Any
    help: str
    traced: bool = True
    """A hyper-parameter (a tuple of values on the command line) or, if False, an option."""
    kind: Any = float
    """An option's type (hyper-parameters are floats)."""


def _lr(default: float, what: str = "") -> Field:
    return Field("lr", "lr", default, f"Adam learning rate{what}.")


_NEGATIVE = (
    Field(
        "negative",
        "negative",
        "sample",
        "The dispreferred action: drawn from the policy "
        "('sample') or its mean ('mean': Table 3's 'w/o stochastic').",
        False,
        Negative,
    ),
    Field(
        "negative_grad",
        "negative_grad",
        "reparam",
        "Gradients through the sampled negative "
        "('reparam'), none through the sample ('detach', PyTorch's dist.sample()) or none "
        "through its log-probability ('stop': BC weighted by the preference loss).",
        False,
        NegativeGrad,
    ),
)


def _preference(beta: float, bc_weight: float, margin: float, *extra: Field) -> tuple:
    return (
        Field("beta", "beta", beta, "Scale of the log-likelihood margin."),
        Field("lam", "bc_weight", bc_weight, "Weight of the BC term -log pi(a_E|s)."),
        Field("margin", "margin", margin, "Target margin of the preference loss."),
        _lr(3e-4),
        *_NEGATIVE,
        *extra,
    )


FIELDS: dict[str, tuple[Field, ...]] = {
    "bc": (_lr(3e-4),),
    "bc_mse": (_lr(3e-4),),
    "bc_ent": (
        Field("alpha", "entropy_weight", 0.1, "Weight of the entropy bonus (alpha)."),
        _lr(3e-4),
    ),
    "poil": (
        Field("beta", "beta", 0.2, "beta of Eq. 3: scale of the log-likelihood margin."),
        Field("lam", "bc_weight", 0.0, "lambda of Eq. 5: weight of the BC term."),
        _lr(3e-4),
        Field(
            "sigmoid",
            "sigmoid",
            True,
            "The log-sigmoid preference loss (Eq. 3), or the linear "
            "loss of Eq. 6 (False: Table 3's 'w/o sigmoid').",
            False,
            bool,
        ),
        *_NEGATIVE,
    ),
    "odice": (
        Field(
            "lam",
            "residual_weight",
            0.4,
            "O-DICE's Lambda: weight of the residual term against (1 - Lambda) V(s).",
        ),
        Field("eta", "backward_weight", 1.0, "O-DICE's eta: weight of the backward residual."),
        _lr(1e-4),
        Field(
            "weight_decay",
            "weight_decay",
            1e-5,
            "L2 weight decay of the policy (PyTorch Adam style).",
        ),
    ),
    "iq_learn": (
        Field("alpha", "temperature", 0.01, "The soft actor's temperature (alpha)."),
        Field("actor_lr", "actor_lr", 3e-5, "The actor's learning rate."),
        _lr(3e-4, " of the critic"),
        Field(
            "q_bound",
            "q_bound",
            "tanh",
            "Bound Q by tanh(raw) / (1 - gamma) ('tanh') or leave it unbounded ('none').",
            False,
            Literal["tanh", "none"],
        ),
    ),
    "mcnn": (
        Field(
            "lam",
            "distance_scale",
            1.0,
            "lambda in exp(-10 lambda d): how fast the action "
            "leaves the nearest memory's with the distance d.",
        ),
        _lr(3e-4),
        Field(
            "memory_frac",
            "memory_frac",
            0.1,
            "Memories as a fraction of the training rows.",
            False,
            float,
        ),
        Field(
            "lipschitz",
            "lipschitz",
            1.0,
            "L, the bound on the network's part of the action.",
            False,
            float,
        ),
        Field(
            "memory_seed",
            "memory_seed",
            0,
            "Seed of the neural gas that builds the memories.",
            False,
            int,
        ),
    ),
    "valuedice": (
        _lr(1e-3, " of nu"),
        Field("actor_lr", "actor_lr", 1e-5, "The actor's learning rate."),
    ),
    "simpo": _preference(2.0, 1.0, 1.0),
    "slic_hf": _preference(1.0, 1.0, 1.0),
    "rrhf": _preference(1.0, 1.0, 0.0),
    "orpo": _preference(
        1.0,
        0.1,
        0.0,
        Field(
            "box_halfwidth",
            "box_halfwidth",
            0.05,
            "Half-width of the action box whose probability stands for an action's probability.",
            False,
            float,
        ),
    ),
    "dpo": _preference(
        0.2,
        0.0,
        0.0,
        Field(
            "ref_steps",
            "ref_steps",
            10_000,
            "BC updates before the policy is frozen as the reference.",
            False,
            int,
        ),
    ),
}

HPARAM_FIELDS = tuple(dict.fromkeys(f.name for fs in FIELDS.values() for f in fs if f.traced))
"""Every ``TrainConfig`` field that is some algorithm's hyper-parameter."""
OPTION_FIELDS = tuple(dict.fromkeys(f.name for fs in FIELDS.values() for f in fs if not f.traced))
"""Every ``TrainConfig`` field that is some algorithm's option."""


def own_flag(algo: str, name: str) -> str:
    """The algorithm's own name (``poil train NAME``'s flag, without dashes) of the shared
    ``TrainConfig`` field ``name``: ``lam`` is ``bc_weight`` for poil, ``distance_scale`` for
    mcnn; a field the algorithm does not declare keeps its name."""
    return next((f.flag for f in FIELDS.get(algo, ()) if f.name == name), name)
