"""``TrainConfig``: everything that determines a training run's numbers.

Apart from ``poil.train.run`` so that the command line can describe it (``poil train --help``)
without importing JAX.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, get_args

from poil.algos.fields import FIELDS, Negative, NegativeGrad
from poil.validation import (
    ConfigError,
    flag,
    require_bool,
    require_choice,
    require_float,
    require_floats,
    require_int,
    require_widths,
)

_CHOICES = {
    "head": ("gauss", "tanh"),
    "log_std": ("state", "vector"),
    "negative": get_args(Negative),
    "negative_grad": get_args(NegativeGrad),
    "q_bound": ("tanh", "none"),
}
_REQUIRED = ("head", "log_std")


def selection_label(traj: int | None, demos: int | None) -> str:
    """The name of a data selection in run directories, summaries and results stores:
    ``traj1`` (the K-th trajectory), ``demos5000`` (the first N) or ``all``."""
    return f"traj{traj}" if traj else (f"demos{demos}" if demos else "all")


@dataclass(frozen=True)
class AlgorithmChoice:
    """Which algorithm trains (first on the command line: ``poil train --algo NAME``)."""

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


@dataclass(frozen=True)
class TrainConfig(RunSettings, AlgorithmChoice):
    """Everything that determines a run's numbers: the run's settings, the algorithm and its
    hyper-parameters and options, under field names the algorithms share (what each means
    for each algorithm, with its own name: ``poil train NAME --help``, ``poil.algos.fields``)."""

    beta: tuple[float, ...] | None = None
    """beta of the preference losses (poil 0.2, dpo 0.2, orpo 1, rrhf 1, simpo 2, slic_hf 1);
    several values train as members of one program. None: the algorithm's default."""
    lam: tuple[float, ...] | None = None
    """lambda: the BC weight of POIL and the preference family (poil 0, dpo 0, orpo 0.1, rrhf 1,
    simpo 1, slic_hf 1), O-DICE's Lambda (odice 0.4), MCNN's distance scale (mcnn 1). None:
    the algorithm's default."""
    lr: tuple[float, ...] | None = None
    """Adam learning rate(s), the critic's where there is one: 0.0003 (odice 0.0001, valuedice
    0.001). None: the algorithm's default."""
    actor_lr: tuple[float, ...] | None = None
    """The actor's learning rate (iq_learn 3e-05, valuedice 1e-05). None: the default."""
    margin: tuple[float, ...] | None = None
    """The preference family's target margin (dpo 0, orpo 0, rrhf 0, simpo 1, slic_hf 1). None:
    the algorithm's default."""
    alpha: tuple[float, ...] | None = None
    """bc_ent: weight of the entropy bonus (0.1); iq_learn: the temperature (0.01). None: the
    algorithm's default."""
    eta: tuple[float, ...] | None = None
    """O-DICE: weight of the backward residual (odice 1). None: the algorithm's default."""
    weight_decay: tuple[float, ...] | None = None
    """O-DICE: L2 weight decay of the policy, PyTorch Adam style (odice 1e-05). None: the
    algorithm's default."""
    sigmoid: bool | None = None
    """POIL: log-sigmoid preference loss (True) or the linear loss of Eq. 6 (False)."""
    negative: Negative | None = None
    """POIL: negative action drawn from the policy ('sample') or its mean ('mean')."""
    negative_grad: NegativeGrad | None = None
    """POIL: let gradients flow through the sampled negative ('reparam'), not through the sample
    ('detach'), or not through its log-probability at all ('stop')."""
    ref_steps: int | None = None
    """dpo: BC updates before the policy is frozen as the reference."""
    box_halfwidth: float | None = None
    """orpo: half-width of the action box whose probability defines the odds."""
    q_bound: Literal["tanh", "none"] | None = None
    """iq_learn: bound Q by tanh(raw) / (1 - gamma) ('tanh', default) or leave it unbounded."""
    memory_frac: float | None = None
    """mcnn: memories as a fraction of the training rows (default 0.1)."""
    lipschitz: float | None = None
    """mcnn: L, the bound on the network's part of the action (default 1.0)."""
    memory_seed: int | None = None
    """mcnn: seed of the neural gas that builds the memories (default 0)."""

    def validate(self) -> TrainConfig:
        """Every field in its range and among its choices (``ConfigError`` naming the first
        that is not); returns the config. Which hyper-parameters and options the chosen
        algorithm has is checked by ``poil.train.run.check_algorithm`` (it needs the registry)."""
        if not self.algo:
            raise ConfigError("--algo is required (see `poil train --help` for the list)")
        if self.algo not in FIELDS:  # the registry's names, without importing it
            from poil.algos import unknown_algorithm

            raise unknown_algorithm(self.algo, FIELDS)
        if not self.task:
            raise ConfigError("--task is required")
        if not self.dataset:
            raise ConfigError("--dataset is required")
        for name in ("steps", "seeds", "batch_size", "chunk", "eval_episodes"):
            require_int(name, getattr(self, name), 1)
        for name in ("seed_offset", "eval_every", "eval_dense_every", "eval_dense_window"):
            require_int(name, getattr(self, name), 0)
        require_int("eval_seed", self.eval_seed, 0)
        for name in ("traj", "demos"):
            require_int(name, getattr(self, name), 1, optional=True)
        for name in ("ref_steps", "memory_seed"):
            require_int(name, getattr(self, name), 0, optional=True)
        require_widths("hidden", self.hidden)
        for name in ("beta", "lr", "actor_lr"):
            require_floats(name, getattr(self, name), 0.0, low_open=True)
        for name in ("lam", "margin", "alpha", "eta", "weight_decay"):
            require_floats(name, getattr(self, name), 0.0)
        require_float("tanh_eps", self.tanh_eps, 0.0, 1.0, low_open=True, high_open=True)
        require_float("log_std_min", self.log_std_min)
        require_float("log_std_max", self.log_std_max)
        if self.log_std_min >= self.log_std_max:
            raise ConfigError(
                f"--log-std-min / --log-std-max: expected min < max, got {self.log_std_min!r} "
                f"and {self.log_std_max!r}"
            )
        require_float("box_halfwidth", self.box_halfwidth, 0.0, low_open=True, optional=True)
        require_float("memory_frac", self.memory_frac, 0.0, 1.0, low_open=True, optional=True)
        require_float("lipschitz", self.lipschitz, 0.0, low_open=True, optional=True)
        require_bool("sigmoid", self.sigmoid, optional=True)
        require_bool("normalize_obs", self.normalize_obs)
        for name, choices in _CHOICES.items():
            require_choice(name, getattr(self, name), choices, optional=name not in _REQUIRED)
        return self

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> TrainConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        d = {k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items() if k in known}
        return cls(**d)

    def digest(self) -> str:
        return hashlib.sha256(json.dumps(self.to_json(), sort_keys=True).encode()).hexdigest()[:8]

    def default_run_dir(self, root: str | Path = "runs") -> Path:
        sel = selection_label(self.traj, self.demos)
        return Path(root) / f"{self.algo}_{self.task}_{sel}_{self.digest()}"


def config_differences(recorded: TrainConfig, given: TrainConfig) -> tuple[str, ...]:
    """Each field two configs differ in, as ``--steps: 200 recorded, 400 given``."""

    def shown(value: Any) -> str:
        return " ".join(map(str, value)) if isinstance(value, tuple) else str(value)

    return tuple(
        f"{flag(f.name)}: {shown(getattr(recorded, f.name))} recorded, "
        f"{shown(getattr(given, f.name))} given"
        for f in dataclasses.fields(TrainConfig)
        if getattr(recorded, f.name) != getattr(given, f.name)
    )


_POLICY_FIELDS = (
    "head",
    "tanh_eps",
    "log_std",
    "log_std_min",
    "log_std_max",
    "hidden",
    "normalize_obs",
)


def setting_flags(cfg: TrainConfig) -> str:
    """What sets a run apart beyond its hyper-parameters, as the flags that give it: the policy
    fields that differ from the defaults (the clamp with the tanh head only) and every option
    the run sets, under the algorithm's own names (``--head tanh --tanh-eps 0.001
    --negative-grad detach``); "" for the defaults."""
    from poil.algos.fields import OPTION_FIELDS, own_flag

    defaults = TrainConfig()
    shown = []
    for name in (*_POLICY_FIELDS, *OPTION_FIELDS):
        value = getattr(cfg, name)
        if name == "tanh_eps" and cfg.head != "tanh":
            continue
        if value is None or (name in _POLICY_FIELDS and value == getattr(defaults, name)):
            continue
        if isinstance(value, bool):
            shown.append(flag(own_flag(cfg.algo, name)) + ("" if value else " false"))
            continue
        value = (
            " ".join(map(str, value))
            if isinstance(value, tuple)
            else f"{value:g}"
            if isinstance(value, float)
            else value
        )
        shown.append(f"{flag(own_flag(cfg.algo, name))} {value}")
    return " ".join(shown)


def hparams_label(algo: str, hparams: dict[str, float]) -> str:
    """A member's hyper-parameters under the algorithm's own names: ``beta=0.2, bc_weight=0``."""
    from poil.algos.fields import own_flag

    return ", ".join(f"{own_flag(algo, k)}={v:g}" for k, v in hparams.items())


@dataclass
class Member:
    """One member of a run's program: a seed and its setting of the traced hyper-parameters."""

    seed: int
    hparams: dict[str, float] = field(default_factory=dict)
