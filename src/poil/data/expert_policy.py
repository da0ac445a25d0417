"""An expert policy as a numpy Gaussian MLP: the forward pass every expert file format reads
into (:mod:`poil.data.expert_files` reads the files; :func:`poil.data.policy_file.as_expert`
reads a ``poil-policy/1`` file). Everything is computed in float64: the forward pass is tiny.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from poil.data.dataset import DataError

TQC_LOG_STD_MIN, TQC_LOG_STD_MAX = -20.0, 2.0  # SB3's LOG_STD_MIN / LOG_STD_MAX

ACTIVATIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "tanh": np.tanh,
    "relu": lambda v: np.maximum(v, 0.0),
    "elu": lambda v: np.where(v > 0.0, v, np.expm1(np.minimum(v, 0.0))),
    "silu": lambda v: v / (1.0 + np.exp(-v)),
}
"""The hidden layers' nonlinearities, by name: expert files' and every one
``poil.nets.mlp.ACTIVATIONS`` trains with."""


@dataclass(frozen=True, eq=False)
class ExpertPolicy:
    """A Gaussian MLP expert (optionally tanh-squashed), read from an npz file.

    ``x = (obs - in_shift) / in_scale``; hidden layers ``h = act(h @ W + b)``; ``u = h @ W_L +
    b_L``; ``mean = u * out_scale + out_shift``. Log-std is ``log_std`` (a constant) or
    ``clip(h_last @ W_ls + b_ls, ...)`` (a head). With ``squash`` the action is ``tanh(.)``
    rescaled to ``[low, high]``; otherwise it is clipped to ``[low, high]``.
    """

    path: str
    kind: str  # "mlp-npz" (MuJoCo: Berkeley, TQC), "dapg" (Adroit), "poil-actor/1", "poil-policy/1"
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
        act = ACTIVATIONS[self.activation]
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
