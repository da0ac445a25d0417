"""Each algorithm's parameters, declared once: a frozen dataclass per algorithm whose fields are
its hyper-parameters (traced: several values train as members of one program) and its options
(static), under the names that say what they are (``bc_weight``, ``distance_scale``), with
their defaults, help and ranges. ``poil train NAME`` is built from them, ``TrainConfig.params``
holds one, the algorithm's ``Hparams`` is made from it (``poil.algos.base.hparams_struct``).

A field left None is the algorithm's default. Run records (a run directory's config, results
stores, group keys) have spelled the parameters with one shared set of names since the first runs
(``lam`` for POIL's BC weight, O-DICE's Lambda and MCNN's distance scale): ``record`` names a
field's record name where it differs, and :func:`to_record` / :meth:`Params.from_record`
translate, so every recorded config keeps its digest (``tests/algos/test_params.py``).

Plain data, no JAX: ``poil train NAME --help`` answers at once.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, ClassVar, Literal, get_args

from poil.validation import (
    ConfigError,
    flag,
    require_bool,
    require_choice,
    require_float,
    require_floats,
    require_int,
)

Negative = Literal["sample", "mean"]
"""The dispreferred action of a preference pair: a policy sample or the policy's mean."""
NegativeGrad = Literal["reparam", "detach", "stop"]
"""Gradients through the negative: the reparameterised sample's path ('reparam'), none through
the sample ('detach', PyTorch's ``dist.sample()``), none through its log-probability ('stop')."""
QBound = Literal["tanh", "none"]


@dataclass(frozen=True)
class Param:
    """What a field of a :class:`Params` is (its dataclass metadata)."""

    default: Any
    help: str
    traced: bool
    kind: Any = float
    """An option's type (hyper-parameters are floats)."""
    record: str | None = None
    """The name run records give it, where it is not the field's."""
    low: float = 0.0
    high: float | None = None
    low_open: bool = False


def hparam(default: float, help: str, *, record: str | None = None, positive: bool = False):
    """A hyper-parameter field: a tuple of values (members of one program), or None."""
    meta = Param(default, help, True, float, record, low_open=positive)
    return dataclasses.field(default=None, metadata={"param": meta})


def option(default: Any, help: str, kind: Any, **limits: Any):
    """An option field (static: one value per run), or None. ``limits``: ``low``, ``high``,
    ``low_open`` of a number."""
    meta = Param(default, help, False, kind, **limits)
    return dataclasses.field(default=None, metadata={"param": meta})


@dataclass(frozen=True)
class Params:
    """The base of every algorithm's parameters; see the module docstring."""

    algo: ClassVar[str]

    @classmethod
    def declared(cls) -> dict[str, Param]:
        """Every field's :class:`Param`, in declaration order."""
        return {f.name: f.metadata["param"] for f in dataclasses.fields(cls)}

    @classmethod
    def hparam_names(cls) -> tuple[str, ...]:
        return tuple(n for n, p in cls.declared().items() if p.traced)

    @classmethod
    def option_names(cls) -> tuple[str, ...]:
        return tuple(n for n, p in cls.declared().items() if not p.traced)

    @classmethod
    def default(cls, name: str) -> Any:
        return cls.declared()[name].default

    @classmethod
    def record_name(cls, name: str) -> str:
        return cls.declared()[name].record or name

    @classmethod
    def own_name(cls, record: str) -> str:
        """The field whose record name is ``record`` (``lam`` is poil's ``bc_weight``)."""
        for name, p in cls.declared().items():
            if (p.record or name) == record:
                return name
        raise ConfigError(
            f"{cls.algo} has no parameter {flag(record)} "
            f"(it has {', '.join(flag(n) for n in cls.declared())})"
        )

    @classmethod
    def from_record(cls, values: dict[str, Any]) -> Params:
        """From record names (None: unset); a name the algorithm does not have is refused."""
        own = {cls.own_name(k): v for k, v in values.items() if v is not None}
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in own.items()})

    def given(self) -> dict[str, Any]:
        """The fields set (not None), by field name."""
        return {n: v for n in self.declared() if (v := getattr(self, n)) is not None}

    def grid(self) -> dict[str, tuple[float, ...]]:
        """Each hyper-parameter's values (the default where unset), by record name: the
        members' hyper-parameters as runs record them."""
        return {
            self.record_name(n): tuple(getattr(self, n) or (p.default,))
            for n, p in self.declared().items()
            if p.traced
        }

    def chosen_options(self) -> dict[str, Any]:
        """The options set, by field name (the algorithm's ``Config`` fields)."""
        return {n: v for n, v in self.given().items() if not self.declared()[n].traced}

    def validate(self) -> None:
        """Each field set in its range and among its choices (``ConfigError`` naming it)."""
        for name, p in self.declared().items():
            value = getattr(self, name)
            if p.traced:
                require_floats(name, value, p.low, low_open=p.low_open)
            elif p.kind is bool:
                require_bool(name, value, optional=True)
            elif p.kind is int:
                require_int(name, value, int(p.low), optional=True)
            elif p.kind is float:
                limits = {"high": p.high, "low_open": p.low_open, "high_open": False}
                require_float(name, value, p.low, optional=True, **limits)
            else:
                require_choice(name, value, get_args(p.kind), optional=True)


def to_record(params: Params) -> dict[str, Any]:
    """``params`` under the record's names, every record name present (None: unset), as run
    records have always stored them."""
    out: dict[str, Any] = dict.fromkeys(RECORD_NAMES)
    out.update({params.record_name(n): v for n, v in params.given().items()})
    return out


_NEGATIVE_HELP = (
    "The dispreferred action: drawn from the policy ('sample') or its mean ('mean': Table 3's "
    "'w/o stochastic')."
)
_NEGATIVE_GRAD_HELP = (
    "Gradients through the sampled negative ('reparam'), none through the sample ('detach', "
    "PyTorch's dist.sample()) or none through its log-probability ('stop': BC weighted by the "
    "preference loss)."
)
_LR = "Adam learning rate."


@dataclass(frozen=True)
class BCParams(Params):
    algo: ClassVar[str] = "bc"
    lr: tuple[float, ...] | None = hparam(3e-4, _LR, positive=True)


@dataclass(frozen=True)
class BCMSEParams(BCParams):
    algo: ClassVar[str] = "bc_mse"


@dataclass(frozen=True)
class BCEntropyParams(Params):
    algo: ClassVar[str] = "bc_ent"
    entropy_weight: tuple[float, ...] | None = hparam(
        0.1, "Weight of the entropy bonus (alpha).", record="alpha"
    )
    lr: tuple[float, ...] | None = hparam(3e-4, _LR, positive=True)


@dataclass(frozen=True)
class POILParams(Params):
    algo: ClassVar[str] = "poil"
    beta: tuple[float, ...] | None = hparam(
        0.2, "beta of Eq. 3: scale of the log-likelihood margin.", positive=True
    )
    bc_weight: tuple[float, ...] | None = hparam(
        0.0, "lambda of Eq. 5: weight of the BC term.", record="lam"
    )
    lr: tuple[float, ...] | None = hparam(3e-4, _LR, positive=True)
    sigmoid: bool | None = option(
        True,
        "The log-sigmoid preference loss (Eq. 3), or the linear loss of Eq. 6 (False: Table 3's "
        "'w/o sigmoid').",
        bool,
    )
    negative: Negative | None = option("sample", _NEGATIVE_HELP, Negative)
    negative_grad: NegativeGrad | None = option("reparam", _NEGATIVE_GRAD_HELP, NegativeGrad)


@dataclass(frozen=True)
class ODICEParams(Params):
    algo: ClassVar[str] = "odice"
    residual_weight: tuple[float, ...] | None = hparam(
        0.4,
        "O-DICE's Lambda: weight of the residual term against (1 - Lambda) V(s).",
        record="lam",
    )
    backward_weight: tuple[float, ...] | None = hparam(
        1.0, "O-DICE's eta: weight of the backward residual.", record="eta"
    )
    lr: tuple[float, ...] | None = hparam(1e-4, _LR, positive=True)
    weight_decay: tuple[float, ...] | None = hparam(
        1e-5, "L2 weight decay of the policy (PyTorch Adam style)."
    )


@dataclass(frozen=True)
class IQLearnParams(Params):
    algo: ClassVar[str] = "iq_learn"
    temperature: tuple[float, ...] | None = hparam(
        0.01, "The soft actor's temperature (alpha).", record="alpha"
    )
    actor_lr: tuple[float, ...] | None = hparam(3e-5, "The actor's learning rate.", positive=True)
    lr: tuple[float, ...] | None = hparam(3e-4, "Adam learning rate of the critic.", positive=True)
    q_bound: QBound | None = option(
        "tanh",
        "Bound Q by tanh(raw) / (1 - gamma) ('tanh') or leave it unbounded ('none').",
        QBound,
    )


@dataclass(frozen=True)
class MCNNParams(Params):
    algo: ClassVar[str] = "mcnn"
    distance_scale: tuple[float, ...] | None = hparam(
        1.0,
        "lambda in exp(-10 lambda d): how fast the action leaves the nearest memory's with the "
        "distance d.",
        record="lam",
    )
    lr: tuple[float, ...] | None = hparam(3e-4, _LR, positive=True)
    memory_frac: float | None = option(
        0.1, "Memories as a fraction of the training rows.", float, high=1.0, low_open=True
    )
    lipschitz: float | None = option(
        1.0, "L, the bound on the network's part of the action.", float, low_open=True
    )
    memory_seed: int | None = option(0, "Seed of the neural gas that builds the memories.", int)


@dataclass(frozen=True)
class ValueDICEParams(Params):
    algo: ClassVar[str] = "valuedice"
    lr: tuple[float, ...] | None = hparam(1e-3, "Adam learning rate of nu.", positive=True)
    actor_lr: tuple[float, ...] | None = hparam(1e-5, "The actor's learning rate.", positive=True)


def _preference(algo: str, beta: float, bc_weight: float, margin: float, *extra) -> type[Params]:
    """The preference family's parameters (one ``Hparams`` for all five), with ``algo``'s
    defaults; ``extra``: its own options, as (name, type, field)."""
    fields = [
        (
            "beta",
            tuple[float, ...] | None,
            hparam(beta, "Scale of the log-likelihood margin.", positive=True),
        ),
        (
            "bc_weight",
            tuple[float, ...] | None,
            hparam(bc_weight, "Weight of the BC term -log pi(a_E|s).", record="lam"),
        ),
        (
            "margin",
            tuple[float, ...] | None,
            hparam(margin, "Target margin of the preference loss."),
        ),
        ("lr", tuple[float, ...] | None, hparam(3e-4, _LR, positive=True)),
        ("negative", Negative | None, option("sample", _NEGATIVE_HELP, Negative)),
        (
            "negative_grad",
            NegativeGrad | None,
            option("reparam", _NEGATIVE_GRAD_HELP, NegativeGrad),
        ),
        *extra,
    ]
    name = "".join(part.title() for part in algo.split("_")) + "Params"
    return dataclasses.make_dataclass(
        name, fields, bases=(Params,), frozen=True, namespace={"algo": algo}
    )


PARAMS: dict[str, type[Params]] = {
    p.algo: p
    for p in (
        BCParams,
        BCMSEParams,
        BCEntropyParams,
        POILParams,
        ODICEParams,
        IQLearnParams,
        MCNNParams,
        ValueDICEParams,
        _preference("simpo", 2.0, 1.0, 1.0),
        _preference("slic_hf", 1.0, 1.0, 1.0),
        _preference("rrhf", 1.0, 1.0, 0.0),
        _preference(
            "orpo",
            1.0,
            0.1,
            0.0,
            (
                "box_halfwidth",
                float | None,
                option(
                    0.05,
                    "Half-width of the action box whose probability stands for an action's "
                    "probability.",
                    float,
                    low_open=True,
                ),
            ),
        ),
        _preference(
            "dpo",
            0.2,
            0.0,
            0.0,
            (
                "ref_steps",
                int | None,
                option(10_000, "BC updates before the policy is frozen as the reference.", int),
            ),
        ),
    )
}
"""Every algorithm's parameters, by algorithm name (the registry's names)."""

RECORD_NAMES = tuple(
    dict.fromkeys(p.record or n for cls in PARAMS.values() for n, p in cls.declared().items())
)
"""Every record name of some algorithm's parameter: the keys a run's record holds them under."""


def params_of(algo: str) -> type[Params]:
    """The parameters of ``algo`` (an unknown name: the registry's error, with a hint)."""
    if algo not in PARAMS:
        from poil.algos import unknown_algorithm

        raise unknown_algorithm(algo, PARAMS)
    return PARAMS[algo]


def own_flag(algo: str, record: str) -> str:
    """``algo``'s name (without dashes) for the record name ``record``: ``lam`` is
    ``bc_weight`` for poil, ``distance_scale`` for mcnn; a name it does not have stays."""
    try:
        return PARAMS[algo].own_name(record)
    except (KeyError, ConfigError):
        return record
