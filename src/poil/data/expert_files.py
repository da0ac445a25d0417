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
``"poil-policy/1"`` (:mod:`poil.data.policy_file`: what ``poil export`` and ``poil expert
export`` write; a Gaussian-MLP policy of either head is an expert) and ``"poil-actor/1"``
(:data:`POIL_ACTOR`, what ``poil expert export`` wrote before: read, never written).

Every format reads into :class:`poil.data.expert_policy.ExpertPolicy` (float64 numpy).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from poil.data import policy_file
from poil.data.dataset import DataError
from poil.data.expert_policy import ACTIVATIONS, ExpertPolicy
from poil.envs.tasks import Task, env_spaces
from poil.io import file_sha256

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
        activation=r.string("hidden_activation", tuple(ACTIVATIONS)),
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
"""poil's own actor file as ``poil expert export`` wrote it before it wrote ``poil-policy/1``
(the embedded Hopper expert is one; read, never written any more): keys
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
        variant="poil",
    )


def _load_poil_policy(path: Path, r: _Reader) -> ExpertPolicy:
    return policy_file.as_expert(path)


EXPERT_FORMATS: dict[str, Callable[[Path, _Reader], ExpertPolicy]] = {
    policy_file.FORMAT: _load_poil_policy,
    POIL_ACTOR: _load_poil_actor,
}
"""The loader of each top-level ``format`` string."""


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
            if loader is None:
                raise DataError(
                    f"{path}: field 'format': expected one of {sorted(EXPERT_FORMATS)} "
                    f"(expert formats), got {fmt!r}"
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
