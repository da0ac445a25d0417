"""Expert policies stored as plain numpy ``.npz`` weights (``shared/experts/*/README.md``).

Formats, detected from the keys (``np.load(..., allow_pickle=False)``):

* ``mlp-npz`` (MuJoCo; Berkeley hw1 and rl-baselines3-zoo TQC experts): ``n_layers``, ``W{i}``
  with shape (in, out), ``b{i}``, ``obs_mean``, ``obs_std``, ``action_low``, ``action_high``,
  ``hidden_activation``, ``output_activation``.

  - Berkeley (``output_activation="identity"``): ``y = MLP((obs - mean) / std)``; deterministic
    action ``clip(y, low, high)``; stochastic ``clip(y + exp(logstd_const) * N(0, I), low, high)``.
  - TQC (``"tanh"``): SB3 squashed Gaussian. ``u = h_last @ W_last + b_last``, ``log_std =
    clip(h_last @ W_logstd + b_logstd, -20, 2)``; deterministic ``tanh(u)``; stochastic
    ``tanh(u + exp(log_std) * N(0, I))``; both rescaled to ``[low, high]`` (identity for ±1).

* ``dapg`` (Adroit; mjrl Gaussian MLP): ``W{i}`` with shape (out, in), ``b{i}``, ``in_shift``,
  ``in_scale``, ``out_shift``, ``out_scale``, ``log_std``. ``h = (obs - in_shift) / (in_scale +
  1e-8)``, tanh hidden layers, ``mean = (W_last h + b_last) * out_scale + out_shift``; stochastic
  ``clip(mean + exp(log_std) * N(0, I), -1, 1)`` as D4RL recorded it.

A file with a top-level ``format`` string is dispatched on it through :data:`EXPERT_FORMATS`:
``"poil-actor/1"`` (:data:`POIL_ACTOR`, poil's exported actor) here, ``"poil-policy/1"`` once
``poil.policy`` has registered it.

Everything is computed in float64 numpy: the forward pass is tiny.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from poil.data.dataset import DataError
from poil.io import file_sha256
from poil.tasks import Task, env_spaces

TQC_LOG_STD_MIN, TQC_LOG_STD_MAX = -20.0, 2.0  # SB3's LOG_STD_MIN / LOG_STD_MAX
EXPERTS_ENV = "POIL_EXPERTS"
"""The environment variable naming the folder of expert weights when ``--experts`` is not given
(``mujoco/*.npz`` and ``adroit/*.npz`` below it, as ``shared/experts`` is laid out)."""


def experts_folder(flag: str | os.PathLike | None) -> Path | None:
    """The folder of expert weights: ``flag`` (``--experts``) if given, else ``$POIL_EXPERTS``,
    else None (a command that must collect data says so: :func:`require_experts`)."""
    chosen = flag if flag is not None else os.environ.get(EXPERTS_ENV) or None
    return None if chosen is None else Path(chosen)


def require_experts(folder: Path | None, needed_for: str) -> Path:
    """``folder``, or a one-line error naming both ways of giving it."""
    if folder is None:
        raise DataError(
            f"{needed_for}: no folder of expert weights (pass --experts DIR or set "
            f"{EXPERTS_ENV}=DIR; neither is set)"
        )
    return folder


DAPG_SCALE_EPS = 1e-8  # mjrl FCNetwork: (x - in_shift) / (in_scale + 1e-8)

_ACTIVATIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "tanh": np.tanh,
    "relu": lambda v: np.maximum(v, 0.0),
}


@dataclass(frozen=True, eq=False)
class ExpertPolicy:
    """A Gaussian MLP expert (optionally tanh-squashed), read from an npz file.

    ``x = (obs - in_shift) / in_scale``; hidden layers ``h = act(h @ W + b)``; ``u = h @ W_L +
    b_L``; ``mean = u * out_scale + out_shift``. Log-std is ``log_std`` (a constant) or
    ``clip(h_last @ W_ls + b_ls, ...)`` (a head). With ``squash`` the action is ``tanh(.)``
    rescaled to ``[low, high]``; otherwise it is clipped to ``[low, high]``.
    """

    path: str
    kind: str  # "mlp-npz" (MuJoCo: Berkeley, TQC) or "dapg" (Adroit)
    obs_dim: int
    act_dim: int
    layers: tuple[tuple[np.ndarray, np.ndarray], ...]  # (W (in, out), b (out,)) float64
    activation: str
    in_shift: np.ndarray
    in_scale: np.ndarray
    out_shift: np.ndarray
    out_scale: np.ndarray
    action_low: np.ndarray
    action_high: np.ndarray
    squash: bool
    log_std: np.ndarray | None = None  # (act_dim,) state-independent log-std
    log_std_head: tuple[np.ndarray, np.ndarray] | None = None  # (W, b) on the last hidden layer
    log_std_bounds: tuple[float, float] = (TQC_LOG_STD_MIN, TQC_LOG_STD_MAX)
    sha256: str = ""
    variant: str = ""  # "berkeley", "tqc", "dapg": which documented forward pass

    def _forward(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        """(pre-squash mean, log_std, was_1d), both (B, act_dim) float64."""
        x = np.asarray(obs, dtype=np.float64)
        one = x.ndim == 1
        if one:
            x = x[None]
        if x.ndim != 2 or x.shape[1] != self.obs_dim:
            raise DataError(
                f"{self.path}: observation: expected shape (B, {self.obs_dim}), got {x.shape}"
            )
        h = (x - self.in_shift) / self.in_scale
        act = _ACTIVATIONS[self.activation]
        for W, b in self.layers[:-1]:
            h = act(h @ W + b)
        W, b = self.layers[-1]
        mean = (h @ W + b) * self.out_scale + self.out_shift
        if self.log_std_head is not None:
            Wls, bls = self.log_std_head
            log_std = np.clip(h @ Wls + bls, *self.log_std_bounds)
        elif self.log_std is not None:
            log_std = np.repeat(self.log_std[None], len(mean), axis=0)
        else:
            log_std = np.full(mean.shape, -np.inf)  # deterministic-only policy
        return mean, log_std, one

    def gaussian(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(pre-squash mean, log_std), each (B, act_dim) float64, for a batch of observations."""
        mean, log_std, _ = self._forward(obs)
        return mean, log_std

    def to_action(self, u: np.ndarray) -> np.ndarray:
        """The action within the bounds for pre-squash values ``u``: tanh and rescaling for
        squashing formats, clipping for the others."""
        if self.squash:
            y = np.tanh(u)
            a = self.action_low + 0.5 * (y + 1.0) * (self.action_high - self.action_low)
        else:
            a = u
        # For tanh this only guards against float rounding at the bounds. np.clip's values, at
        # a third of its cost per call on one row (collection calls this every step).
        return np.minimum(np.maximum(a, self.action_low), self.action_high)

    def mean_action(self, obs: np.ndarray) -> np.ndarray:
        """The deterministic action for a batch (B, obs_dim) -> (B, act_dim) float64.

        A single observation (obs_dim,) gives a single action (act_dim,).
        """
        mean, _, one = self._forward(obs)
        a = self.to_action(mean)
        return a[0] if one else a

    def sample_action(
        self, obs: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(action, mean, log_std), each (B, act_dim) float64, for a batch of observations.

        ``action`` is the sampled action within the bounds; ``mean`` is the Gaussian mean before
        clipping (gaussian formats) or ``tanh`` of the pre-squash mean (TQC); ``log_std`` is the
        Gaussian's log-std (pre-squash for TQC). Noise is ``rng.standard_normal((B, act_dim))``.
        """
        pre, log_std, one = self._forward(obs)
        noise = rng.standard_normal(pre.shape)
        action = self.to_action(pre + np.exp(log_std) * noise)
        mean = self.to_action(pre) if self.squash else pre
        if one:
            return action[0], mean[0], log_std[0]
        return action, mean, log_std


# --------------------------------------------------------------------------------- loading


class _Reader:
    """Key access to an npz with DataErrors that name the file, the key and the expectation."""

    def __init__(self, path: Path, z: np.lib.npyio.NpzFile, fmt: str):
        self.path, self.z, self.fmt = path, z, fmt

    def has(self, key: str) -> bool:
        return key in self.z.files

    def raw(self, key: str) -> np.ndarray:
        if key not in self.z.files:
            raise DataError(f"{self.path}: missing key {key!r} ({self.fmt} expert format)")
        try:
            return self.z[key]
        except ValueError as e:  # an object array, which allow_pickle=False refuses
            raise DataError(f"{self.path}: field {key!r}: expected a plain array, got {e}") from e

    def array(self, key: str, shape: tuple[int | None, ...] | None = None) -> np.ndarray:
        arr = self.raw(key)
        if arr.dtype.kind not in "biuf":
            raise DataError(
                f"{self.path}: field {key!r}: expected a numeric array, got dtype {arr.dtype}"
            )
        if shape is not None and (
            arr.ndim != len(shape)
            or any(s is not None and s != d for s, d in zip(shape, arr.shape, strict=True))
        ):
            want = tuple("*" if s is None else s for s in shape)
            raise DataError(f"{self.path}: field {key!r}: expected shape {want}, got {arr.shape}")
        return arr.astype(np.float64)

    def string(self, key: str, choices: tuple[str, ...]) -> str:
        value = str(self.raw(key))
        if value not in choices:
            raise DataError(f"{self.path}: field {key!r}: expected one of {choices}, got {value!r}")
        return value

    def n_layers(self) -> int:
        n = self.array("n_layers", ())
        if n < 1 or n != int(n):
            raise DataError(f"{self.path}: field 'n_layers': expected an integer >= 1, got {n}")
        return int(n)


def _layers(r: _Reader, n: int, transpose: bool) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """(W (in, out), b) per layer, checking that consecutive layers chain."""
    layers = []
    prev = None
    for i in range(n):
        W = r.array(f"W{i}", (None, None))
        if transpose:  # torch nn.Linear stores (out, in)
            W = W.T
        b = r.array(f"b{i}", (W.shape[1],))
        if prev is not None and W.shape[0] != prev:
            raise DataError(
                f"{r.path}: field 'W{i}': expected {prev} inputs (the outputs of layer {i - 1}), "
                f"got {W.shape[0]}"
            )
        prev = W.shape[1]
        layers.append((W, b))
    return tuple(layers)


def _load_mlp_npz(path: Path, r: _Reader) -> ExpertPolicy:
    layers = _layers(r, r.n_layers(), transpose=False)
    obs_dim, act_dim = layers[0][0].shape[0], layers[-1][0].shape[1]
    output = r.string("output_activation", ("identity", "tanh"))
    squash = output == "tanh"
    obs_std = r.array("obs_std", (obs_dim,))
    if (obs_std <= 0).any():
        raise DataError(f"{path}: field 'obs_std': expected positive values, got {obs_std.min()}")
    common = dict(
        path=str(path),
        kind="mlp-npz",
        obs_dim=obs_dim,
        act_dim=act_dim,
        layers=layers,
        activation=r.string("hidden_activation", tuple(_ACTIVATIONS)),
        in_shift=r.array("obs_mean", (obs_dim,)),
        in_scale=obs_std,
        out_shift=np.zeros(act_dim),
        out_scale=np.ones(act_dim),
        action_low=r.array("action_low", (act_dim,)),
        action_high=r.array("action_high", (act_dim,)),
        squash=squash,
    )
    if squash:
        hidden = layers[-1][0].shape[0]
        head = None
        if r.has("W_logstd") or r.has("b_logstd"):
            head = (r.array("W_logstd", (hidden, act_dim)), r.array("b_logstd", (act_dim,)))
        return ExpertPolicy(**common, log_std_head=head, variant="tqc")
    log_std = r.array("logstd_const", (act_dim,)) if r.has("logstd_const") else None
    return ExpertPolicy(**common, log_std=log_std, variant="berkeley")


def _load_dapg(path: Path, r: _Reader) -> ExpertPolicy:
    n = r.n_layers() if r.has("n_layers") else sum(1 for k in r.z.files if k[:1] == "W")
    layers = _layers(r, n, transpose=True)
    obs_dim, act_dim = layers[0][0].shape[0], layers[-1][0].shape[1]
    return ExpertPolicy(
        path=str(path),
        kind="dapg",
        obs_dim=obs_dim,
        act_dim=act_dim,
        layers=layers,
        activation="tanh",
        in_shift=r.array("in_shift", (obs_dim,)),
        in_scale=r.array("in_scale", (obs_dim,)) + DAPG_SCALE_EPS,
        out_shift=r.array("out_shift", (act_dim,)),
        out_scale=r.array("out_scale", (act_dim,)),
        action_low=-np.ones(act_dim),
        action_high=np.ones(act_dim),
        squash=False,
        log_std=r.array("log_std", (act_dim,)),
        variant="dapg",
    )


POIL_ACTOR = "poil-actor/1"
"""poil's own actor file (``poil expert export``, :mod:`poil.expert.export` writes it): keys
``format``, ``head`` ("tanh" | "gauss"), ``n_layers`` L, ``W0..W{L-1}`` (in, out) and ``b0..``,
the last giving the Gaussian mean, ``W_logstd``/``b_logstd`` on the last hidden layer,
``log_std_min``/``log_std_max``, ``obs_mean``, ``obs_std``, ``action_low``, ``action_high``."""


def _load_poil_actor(path: Path, r: _Reader) -> ExpertPolicy:
    layers = _layers(r, r.n_layers(), transpose=False)
    obs_dim, act_dim = layers[0][0].shape[0], layers[-1][0].shape[1]
    hidden = layers[-1][0].shape[0]
    head = r.string("head", ("tanh", "gauss"))
    low, high = r.array("action_low", (act_dim,)), r.array("action_high", (act_dim,))
    squash = head == "tanh"
    obs_std = r.array("obs_std", (obs_dim,))
    if (obs_std <= 0).any():
        raise DataError(f"{path}: field 'obs_std': expected positive values")
    return ExpertPolicy(
        path=str(path),
        kind=POIL_ACTOR,
        obs_dim=obs_dim,
        act_dim=act_dim,
        layers=layers,
        activation=r.string("hidden_activation", ("relu",)),
        in_shift=r.array("obs_mean", (obs_dim,)),
        in_scale=obs_std,
        # gauss: u lives in [-1, 1]-normalised units; map it affinely onto the bounds first
        out_shift=np.zeros(act_dim) if squash else (high + low) / 2,
        out_scale=np.ones(act_dim) if squash else (high - low) / 2,
        action_low=low,
        action_high=high,
        squash=squash,
        log_std_head=(r.array("W_logstd", (hidden, act_dim)), r.array("b_logstd", (act_dim,))),
        log_std_bounds=(float(r.array("log_std_min", ())), float(r.array("log_std_max", ()))),
        sha256=file_sha256(path),
        variant="poil",
    )


# Files with a top-level "format" string dispatch here. Formats that need more than this layer
# register themselves from theirs: "poil-policy/1" when ``poil.policy`` is imported.
EXPERT_FORMATS: dict[str, Callable[[Path, _Reader], ExpertPolicy]] = {POIL_ACTOR: _load_poil_actor}
PLUGIN_FORMATS = {"poil-policy/1": "poil.policy"}
"""Formats registered by a higher layer, and the module that registers each."""


def load_expert(path: str | os.PathLike) -> ExpertPolicy:
    """Read an expert npz, detecting its format from the keys (see the module docstring).
    ``embedded:NAME`` reads the expert shipped with poil (:mod:`poil.embedded`)."""
    from poil.embedded import resolve

    path = Path(resolve(str(path), "expert"))
    if not path.is_file():
        raise DataError(f"{path}: file not found")
    try:
        z = np.load(path, allow_pickle=False)
    except Exception as e:  # BadZipFile, ValueError (pickled object arrays), OSError
        raise DataError(f"{path}: not a readable npz file: {e}") from e
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise DataError(f"{path}: expected an npz archive of named arrays, got a single .npy array")
    with z:
        keys = set(z.files)
        if "format" in keys:
            fmt = str(_Reader(path, z, "?").raw("format"))
            loader = EXPERT_FORMATS.get(fmt)
            if loader is None and fmt in PLUGIN_FORMATS:
                raise DataError(
                    f"{path}: a {fmt} file: `import {PLUGIN_FORMATS[fmt]}` first (it registers "
                    "the format; `poil collect` does)"
                )
            if loader is None:
                raise DataError(
                    f"{path}: field 'format': expected one of "
                    f"{sorted({*EXPERT_FORMATS, *PLUGIN_FORMATS})} (expert formats), got {fmt!r}"
                )
            policy = loader(path, _Reader(path, z, fmt))
        elif {"in_shift", "in_scale", "log_std", "W0"} <= keys:
            policy = _load_dapg(path, _Reader(path, z, "dapg"))
        elif {"W0", "obs_mean", "output_activation"} <= keys:
            policy = _load_mlp_npz(path, _Reader(path, z, "mlp-npz"))
        else:
            raise DataError(
                f"{path}: unknown expert format: expected the keys of the mlp-npz format "
                "(W0.., b0.., n_layers, obs_mean, obs_std, action_low, action_high, "
                "hidden_activation, output_activation) or the dapg format (W0.., b0.., in_shift, "
                f"in_scale, out_shift, out_scale, log_std), got keys {sorted(keys)}"
            )
    return dataclasses.replace(policy, sha256=file_sha256(path))


def load_expert_for(path: str | os.PathLike, task: Task) -> ExpertPolicy:
    """:func:`load_expert`, refused unless the expert's dims are ``task``'s."""
    expert = load_expert(path)
    obs_dim, act_dim, _, _ = env_spaces(task)
    if (expert.obs_dim, expert.act_dim) != (obs_dim, act_dim):
        raise DataError(
            f"{path}: expert dims: expected obs_dim {obs_dim} / act_dim {act_dim} for "
            f"task {task.name} ({task.env_id}), got obs_dim {expert.obs_dim} / act_dim "
            f"{expert.act_dim}"
        )
    return expert
