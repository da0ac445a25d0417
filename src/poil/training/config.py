"""``TrainConfig``: everything that determines a training run's numbers.

Apart from ``poil.training.run`` so that the command line can describe it (``poil train --help``)
without importing JAX.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from poil.algos.params import PARAMS, RECORD_NAMES, Params, own_flag, params_of, to_record
from poil.validation import (
    ConfigError,
    flag,
    require_bool,
    require_choice,
    require_float,
    require_int,
    require_widths,
)

_CHOICES = {
    "head": ("gauss", "tanh"),
    "log_std": ("state", "vector"),
    "activation": ("relu", "tanh", "elu", "silu"),
    "init": ("flax", "torch"),
}


def selection_label(traj: int | None, demos: int | None) -> str:
    """The name of a data selection in run directories, summaries and results stores:
    ``traj1`` (the K-th trajectory), ``demos5000`` (the first N) or ``all``."""
    return f"traj{traj}" if traj else (f"demos{demos}" if demos else "all")


@dataclass(frozen=True)
class AlgorithmChoice:
    """Which algorithm trains (first on the command line: ``poil train NAME``)."""

    algo: str = "poil"
    """Algorithm: poil, bc, bc_ent, bc_mse, dpo, iq_learn, mcnn, odice, orpo, rrhf, simpo,
    slic_hf or valuedice (README, "Algorithms")."""


@dataclass(frozen=True)
class RunSettings:
    """What every algorithm's run has: the data, the training length and seeds, the policy
    network, the evaluation protocol."""

    task: str = "hopper"
    """Task: halfcheetah, hopper, walker2d (v5), halfcheetah-v4, hopper-v4, walker2d-v4, door,
    hammer, pen (100 steps, D4RL's), pen-200, relocate; or a gymnasium id (a task's own id,
    Hopper-v5 or AdroitHandPen-v1, is that task unless --raw-env)."""
    dataset: str = ""
    """Expert data: a Minari dataset id in --data-root (`poil collect` makes one), a Minari
    dataset directory, a D4RL-layout .hdf5 file, a poil .npz file, or embedded:hopper (the
    small Hopper set poil ships)."""
    traj: int | None = None
    """Keep only the K-th trajectory (1-based, the paper's traj1..traj3)."""
    demos: int | None = None
    """Keep only the first N trajectories."""
    steps: int = 100_000
    """Gradient steps per member."""
    seeds: int = 3
    """Seeds per hyper-parameter setting (seed_offset .. seed_offset + seeds - 1)."""
    seed_offset: int = 0
    """First seed."""
    head: Literal["gauss", "tanh"] = "gauss"
    """Policy head: plain Gaussian clipped at the environment, or tanh-squashed Gaussian."""
    hidden: tuple[int, ...] = (256, 256)
    """Hidden layer widths of the policy MLP."""
    normalize_obs: bool = True
    """Normalise states with the demonstrations' mean and std (+1e-3); stored with the policy."""
    tanh_eps: float = 1e-6
    """tanh head: expert actions are clipped to +-(1 - eps) before atanh."""
    log_std_min: float = -5.0
    """Lower clamp of the policy's state-dependent log-std."""
    log_std_max: float = 2.0
    """Upper clamp of the policy's state-dependent log-std."""
    log_std: Literal["state", "vector"] = "state"
    """Policy log-std: an output of the network ('state') or one learned vector ('vector')."""
    activation: Literal["relu", "tanh", "elu", "silu"] = "relu"
    """Nonlinearity between the policy network's hidden layers."""
    init: Literal["flax", "torch"] = "flax"
    """Initialisation of the policy network's layers: flax's default (LeCun-normal kernel, zero
    bias) or PyTorch's nn.Linear default (kernel and bias uniform in +-1/sqrt(fan_in)), what a
    PyTorch implementation starts from."""
    batch_size: int = 256
    """Expert transitions per update, drawn with replacement on the device."""
    chunk: int = 1000
    """Updates per jitted call (the host logs, evaluates and checkpoints between chunks)."""
    eval_every: int = 10_000
    """Evaluate every this many steps (0: only the dense window and the last step)."""
    eval_dense_every: int = 1_000
    """Over the last `eval_dense_window` steps, evaluate this often."""
    eval_dense_window: int = 10_000
    """Length of the final stretch evaluated every `eval_dense_every` steps."""
    eval_episodes: int = 10
    """Episodes per member and evaluation (deterministic actions)."""
    eval_seed: int = 10_000
    """Evaluation episode e resets with seed eval_seed + e (apart from training seeds)."""


RECORDED_WHEN_SET = ("activation", "init")
"""Settings added after runs were stored: a record holds one only where it is not its default,
so every config made before keeps its record and digest (``tests/algos/test_params.py``)."""


@dataclass(frozen=True)
class TrainConfig(RunSettings, AlgorithmChoice):
    """Everything that determines a run's numbers: the run's settings, the algorithm and its
    parameters (``poil.algos.params``: its hyper-parameters and options, None where the
    algorithm's default)."""

    params: Params | None = None
    """The algorithm's parameters (its ``poil.algos.params`` dataclass); None: all defaults."""

    def __post_init__(self) -> None:
        if self.algo not in PARAMS:
            return  # validate() names it
        cls = PARAMS[self.algo]
        if self.params is None:
            object.__setattr__(self, "params", cls())
        elif type(self.params) is not cls:
            raise ConfigError(
                f"{self.algo}: expected its parameters ({cls.__name__}), got "
                f"{type(self.params).__name__}"
            )

    @classmethod
    def build(cls, **fields: Any) -> TrainConfig:
        """A config from run settings and the algorithm's own parameter names in one list:
        ``TrainConfig.build(algo="poil", steps=60, bc_weight=(0.0, 1.0))``."""
        settings = {f.name for f in dataclasses.fields(cls)} - {"params"}
        algo = fields.get("algo", AlgorithmChoice.algo)
        own = {k: v for k, v in fields.items() if k not in settings}
        given = {k: v for k, v in fields.items() if k in settings}
        if algo not in PARAMS and not own:
            return cls(**given)  # validate() names the algorithm
        declared = params_of(algo).declared()
        for name in own:
            if name not in declared:
                raise ConfigError(
                    f"{algo} has no parameter {flag(name)} "
                    f"(it has {', '.join(flag(n) for n in declared)})"
                )
        return cls(**given, params=params_of(algo)(**own))

    def replace_params(self, **own: Any) -> TrainConfig:
        """This config with some of its parameters set (by the algorithm's own names)."""
        return dataclasses.replace(self, params=dataclasses.replace(self.params, **own))

    def validate(self) -> TrainConfig:
        """Every field in its range and among its choices (``ConfigError`` naming the first
        that is not); returns the config."""
        if not self.algo:
            raise ConfigError("an algorithm is required: poil train NAME (`poil train --help`)")
        params_of(self.algo)
        if not self.task:
            raise ConfigError(f"{flag('task')} is required")
        if not self.dataset:
            raise ConfigError(f"{flag('dataset')} is required")
        for name in ("steps", "seeds", "batch_size", "chunk", "eval_episodes"):
            require_int(name, getattr(self, name), 1)
        for name in ("seed_offset", "eval_every", "eval_dense_every", "eval_dense_window"):
            require_int(name, getattr(self, name), 0)
        require_int("eval_seed", self.eval_seed, 0)
        for name in ("traj", "demos"):
            require_int(name, getattr(self, name), 1, optional=True)
        require_widths("hidden", self.hidden)
        require_float("tanh_eps", self.tanh_eps, 0.0, 1.0, low_open=True, high_open=True)
        require_float("log_std_min", self.log_std_min)
        require_float("log_std_max", self.log_std_max)
        if self.log_std_min >= self.log_std_max:
            raise ConfigError(
                f"--log-std-min / --log-std-max: expected min < max, got {self.log_std_min!r} "
                f"and {self.log_std_max!r}"
            )
        require_bool("normalize_obs", self.normalize_obs)
        for name, choices in _CHOICES.items():
            require_choice(name, getattr(self, name), choices)
        self.params.validate()
        return self

    def settings(self) -> dict[str, Any]:
        """The run's settings and algorithm, by field name (everything but the parameters)."""
        return {
            f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "params"
        }

    def to_json(self) -> dict[str, Any]:
        """The run record's config: the settings (those of :data:`RECORDED_WHEN_SET` where
        set), and the parameters under their record names (``poil.algos.params``), every one
        present (None: the default)."""
        settings = self.settings()
        for name in RECORDED_WHEN_SET:
            if settings[name] == getattr(RunSettings, name):
                del settings[name]
        return {**settings, **to_record(self.params)}

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> TrainConfig:
        """From a record; its parameters by their record names."""
        settings = {f.name for f in dataclasses.fields(cls)} - {"params"}
        given = {k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items()}
        algo = given.get("algo", AlgorithmChoice.algo)
        recorded = {k: given[k] for k in RECORD_NAMES if given.get(k) is not None}
        params = params_of(algo).from_record(recorded)
        return cls(**{k: v for k, v in given.items() if k in settings}, params=params)

    def digest(self) -> str:
        return hashlib.sha256(json.dumps(self.to_json(), sort_keys=True).encode()).hexdigest()[:8]

    def default_run_dir(self, root: str | Path = "runs") -> Path:
        sel = selection_label(self.traj, self.demos)
        return Path(root) / f"{self.algo}_{self.task}_{sel}_{self.digest()}"


def config_differences(recorded: TrainConfig, given: TrainConfig) -> tuple[str, ...]:
    """Each field two configs differ in, as ``--steps: 200 recorded, 400 given`` (parameters
    under the algorithm's own names)."""

    def shown(value: Any) -> str:
        return " ".join(map(str, value)) if isinstance(value, tuple) else str(value)

    pairs = [(n, v, given.settings()[n]) for n, v in recorded.settings().items()]
    if recorded.algo == given.algo:
        pairs += [
            (n, getattr(recorded.params, n), getattr(given.params, n))
            for n in recorded.params.declared()
        ]
    return tuple(
        f"{flag(name)}: {shown(old)} recorded, {shown(new)} given"
        for name, old, new in pairs
        if old != new
    )


_POLICY_FIELDS = (
    "head",
    "tanh_eps",
    "log_std",
    "log_std_min",
    "log_std_max",
    "hidden",
    "normalize_obs",
    "activation",
    "init",
)


def setting_flags(cfg: TrainConfig) -> str:
    """What sets a run apart beyond its hyper-parameters, as the flags that give it: the policy
    fields that differ from the defaults (the clamp with the tanh head only) and every option
    the run sets, under the algorithm's own names (``--head tanh --tanh-eps 0.001
    --negative-grad detach``); "" for the defaults."""
    defaults = TrainConfig()
    shown = []
    policy = {n: getattr(cfg, n) for n in _POLICY_FIELDS if getattr(cfg, n) != getattr(defaults, n)}
    if cfg.head != "tanh":
        policy.pop("tanh_eps", None)
    for name, value in {**policy, **cfg.params.chosen_options()}.items():
        if isinstance(value, bool):
            shown.append(flag(name) + ("" if value else " false"))
            continue
        value = (
            " ".join(map(str, value))
            if isinstance(value, tuple)
            else f"{value:g}"
            if isinstance(value, float)
            else value
        )
        shown.append(f"{flag(name)} {value}")
    return " ".join(shown)


def hparams_label(algo: str, hparams: dict[str, float]) -> str:
    """A member's hyper-parameters (as runs record them) under the algorithm's own names:
    ``beta=0.2, bc_weight=0``."""
    return ", ".join(f"{own_flag(algo, k)}={v:g}" for k, v in hparams.items())


@dataclass
class Member:
    """One member of a run's program: a seed and its setting of the traced hyper-parameters."""

    seed: int
    hparams: dict[str, float] = field(default_factory=dict)
