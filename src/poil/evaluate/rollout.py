"""Evaluation: every member x episode steps together, one batched policy call per env step.

Episode e of every evaluation resets its environment with ``seed = eval_seed + e``: the same
start states for every member and every evaluation, and apart from the training seeds. Actions
are deterministic by default. An environment whose episode has ended is not stepped again (no
autoreset), so two episodes are never mixed.

The environments are stepped as one batch on every core where ``poil.envs.batch.batched`` has
a stepper for them (locomotion v5 and Adroit), with the numbers ``env.step`` gives;
``batched=False`` forces the one-``env.step``-at-a-time path.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Any

import jax
import numpy as np

from poil.envs import batch
from poil.envs.tasks import Task
from poil.nets.policy import PolicySpec, act


@dataclass
class EvalResult:
    returns: np.ndarray  # (members, episodes)
    lengths: np.ndarray  # (members, episodes)


class Evaluator:
    """Holds ``members * episodes`` environments and reuses them across evaluations."""

    def __init__(
        self,
        task: Task,
        spec: PolicySpec,
        members: int,
        episodes: int = 10,
        eval_seed: int = 10_000,
        deterministic: bool = True,
        policy: Callable[[Any, Any, Any], Any] | None = None,
        batched: bool = True,
    ) -> None:
        """``policy(params, obs, key)``: one member's environment action (default:
        ``poil.nets.policy.act`` on ``spec``)."""
        self.task, self.spec = task, spec
        self.members, self.episodes, self.eval_seed = members, episodes, eval_seed
        self.deterministic = deterministic
        self.envs = [task.make_env() for _ in range(members * episodes)]
        self._batch = batch.batched(self.envs) if batched else None
        if policy is None:
            policy = partial(act, spec, deterministic=deterministic)
        # params carry a member axis; observations are (members, episodes, obs_dim).
        self._act = jax.jit(jax.vmap(lambda p, o, k: policy(p, o, k)))

    def __call__(self, params: Any, key: jax.Array | None = None) -> EvalResult:
        M, E = self.members, self.episodes
        n = M * E
        seeds = [self.eval_seed + (j % E) for j in range(n)]
        if self._batch is not None:
            first = self._batch.reset(seeds)
        else:
            pairs = zip(self.envs, seeds, strict=True)
            first = np.stack([env.reset(seed=s)[0] for env, s in pairs])
        obs = first.astype(np.float32).reshape(n, -1)
        returns, lengths = np.zeros(n), np.zeros(n, np.int64)
        active = np.ones(n, bool)
        keys = jax.random.split(jax.random.PRNGKey(0) if key is None else key, M)
        while active.any():
            if not self.deterministic:
                keys = jax.vmap(lambda k: jax.random.split(k)[0])(keys)
            actions = np.asarray(self._act(params, obs.reshape(M, E, -1), keys)).reshape(n, -1)
            idx = np.flatnonzero(active)
            if self._batch is not None:
                o, r, terminated, truncated, _ = self._batch.step(actions, active)
                obs[idx], returns[idx] = o, returns[idx] + r
                lengths[idx] += 1
                active[idx[terminated | truncated]] = False
                continue
            for j in idx:
                o, r, terminated, truncated, _ = self.envs[j].step(actions[j])
                returns[j] += r
                lengths[j] += 1
                obs[j] = o
                if terminated or truncated:
                    active[j] = False
        return EvalResult(returns.reshape(M, E), lengths.reshape(M, E))

    def close(self) -> None:
        if self._batch is not None:
            self._batch.close()
        for env in self.envs:
            env.close()


def evaluation_steps(
    total: int, every: int = 10_000, dense_every: int = 1_000, dense_window: int = 10_000
) -> list[int]:
    """The default protocol: every ``every`` steps, plus every ``dense_every`` over the last window.

    For 100k steps: 10k, 20k, ..., 90k and 91k, 92k, ..., 100k (the last ten give the headline
    "average over the last ten evaluations"). The final step is always evaluated.
    """
    points = set(range(every, total + 1, every)) if every > 0 else set()
    if dense_every > 0:
        start = max(total - dense_window, 0)
        points |= set(range(start + dense_every, total + 1, dense_every))
    points.add(total)
    return sorted(p for p in points if 0 < p <= total)
