"""One fused training loop for every algorithm.

The dataset lives on the device. For each member (a seed x hyper-parameter setting), batches are
drawn with ``jax.random`` inside ``lax.scan`` over a chunk of updates; members are stacked on a
leading axis; the whole chunk is one ``jit`` call. The host only sees chunk means.

How the member axis runs (``members``): ``vmap`` batches the members' matmuls together, which is
what an accelerator wants; on a CPU, ``map`` (``lax.map``: one member's whole chunk after
another) keeps one member's working set (~2 MB for a 2x256 policy with Adam) in cache, which
measured ~9% more member-steps/s at 28 members (``benchmarks/RESULTS.md``), and compiles each
member as the same one-member program, so a member's numbers do not depend on how many members
train beside it or on how many devices they are split across.

Randomness: member keys come from the seed alone (``PRNGKey(seed)``; ``fold_in`` 0 for the
algorithm's state, 1 for batch sampling), so a member with seed s starts and samples identically
whatever grid it is trained in (common random numbers across hyper-parameters).

Several devices (``poil.devices`` makes one CPU device per core): the member axis is cut into
contiguous near-equal groups, one per device, and each group's chunk is dispatched to its device
asynchronously, so the groups run at the same time. Groups may differ in size by one: nothing is
padded (27 members on two cores run as 14 + 13, not 28 slots). The state the caller sees (and
checkpoints) is the concatenation in member order and never depends on the device count.
"""

from __future__ import annotations

import hashlib
import io
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any, Literal

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from poil.algos.base import Algorithm, DataStats
from poil.nets.policy import act
from poil.train.checkpoint import atomic_write_bytes


@struct.dataclass
class LoopState:
    """Stacked algorithm states and batch-sampling keys of all members."""

    algo_state: Any
    data_key: jax.Array


def stack(trees: Sequence[Any]) -> Any:
    """Stack a list of identical pytrees along a new leading (member) axis."""
    return jax.tree.map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *trees)


def member_keys(seed: int) -> tuple[jax.Array, jax.Array]:
    root = jax.random.PRNGKey(seed)
    return jax.random.fold_in(root, 0), jax.random.fold_in(root, 1)


def _data_digest(data: dict[str, np.ndarray], config: str) -> str:
    """What a cached ``prepare`` output depends on: the data and the algorithm's config."""
    h = hashlib.sha256(config.encode())
    for name in sorted(data):
        h.update(name.encode())
        h.update(np.ascontiguousarray(data[name]).tobytes())
    return h.hexdigest()


def member_groups(members: int, devices: Sequence[Any] | None = None) -> list[tuple[Any, slice]]:
    """Contiguous slices of the member axis, one per device, sizes differing by at most one
    (``devices`` defaults to every local device of the default backend; never more groups than
    members)."""
    devices = list(devices or jax.local_devices())[: max(members, 1)]
    base, extra = divmod(members, len(devices))
    groups, start = [], 0
    for i, device in enumerate(devices):
        size = base + (i < extra)
        groups.append((device, slice(start, start + size)))
        start += size
    return groups


def member_devices(members: int) -> list[Any]:
    """The devices ``members`` members are split across by default."""
    return [device for device, _ in member_groups(members)]


@dataclass
class Trainer:
    """Trains ``len(seeds)`` members of ``algo`` at once on one dataset."""

    algo: Algorithm
    config: Any
    hparams: Sequence[Any]
    seeds: Sequence[int]
    data: dict[str, np.ndarray]
    stats: DataStats
    batch_size: int = 256
    devices: Sequence[Any] | None = None
    """Devices to split the members across (default: ``member_devices``)."""
    members: Literal["auto", "vmap", "map"] = "auto"
    """How the member axis runs (module docstring); auto: map on a CPU, vmap elsewhere."""
    prepare_cache: Path | None = None
    """Where the algorithm's ``prepare`` output is kept (e.g. MCNN's memories, minutes to build
    for 1M rows), so that a resumed or re-evaluated run does not build it again."""

    def __post_init__(self) -> None:
        if len(self.hparams) != len(self.seeds):
            raise ValueError("one hyper-parameter setting per member is required")
        self.hp = stack(self.hparams)
        if self.algo.prepare is not None:
            extra, aux = self._prepared()
            self.data = {**self.data, **extra}
            self.stats = self.stats._replace(aux=aux)
        self._groups = member_groups(len(self.seeds), self.devices)
        self.device_data = [
            {f: jax.device_put(jnp.asarray(self.data[f]), d) for f in self.algo.batch_fields}
            for d, _ in self._groups
        ]
        """The batch fields, one copy on each group's device."""
        self.num_rows = int(next(iter(self.device_data[0].values())).shape[0])
        self._device_hp = [self._put(self.hp, group) for group in self._groups]
        self._chunks: dict[int, Any] = {}

    def _prepared(self) -> tuple[dict[str, np.ndarray], Any]:
        path = self.prepare_cache
        if path is None:  # nothing to cache: do not hash the data either
            return self.algo.prepare(self.config, self.data)
        digest = _data_digest(self.data, repr(self.config))
        if path.exists():
            with np.load(path) as f:
                if str(f["digest"]) == digest:
                    extra = {k[6:]: f[k] for k in f.files if k.startswith("extra/")}
                    aux = {k[4:]: f[k] for k in f.files if k.startswith("aux/")}
                    return extra, aux
        extra, aux = self.algo.prepare(self.config, self.data)
        if isinstance(aux, dict):
            arrays = {f"extra/{k}": v for k, v in extra.items()}
            arrays.update({f"aux/{k}": np.asarray(v) for k, v in aux.items()})
            buffer = io.BytesIO()
            np.savez(buffer, digest=np.array(digest), **arrays)
            atomic_write_bytes(path, buffer.getvalue())
        return extra, aux

    @property
    def num_members(self) -> int:
        return len(self.seeds)

    def init(self) -> LoopState:
        states, data_keys = [], []
        for seed, hp in zip(self.seeds, self.hparams, strict=True):
            k_algo, k_data = member_keys(seed)
            states.append(self.algo.init(k_algo, self.config, hp, self.stats))
            data_keys.append(k_data)
        return LoopState(stack(states), stack(data_keys))

    def _chunk_fn(self, length: int):
        if length not in self._chunks:
            algo, cfg, batch_size, n = self.algo, self.config, self.batch_size, self.num_rows

            def one_member(algo_state, data_key, hp, data):
                def step(carry, _):
                    state, key = carry
                    key, sub = jax.random.split(key)
                    idx = jax.random.randint(sub, (batch_size,), 0, n)
                    batch = {f: x[idx] for f, x in data.items()}
                    state, metrics = algo.update(cfg, state, batch, hp)
                    return (state, key), metrics

                (algo_state, data_key), metrics = jax.lax.scan(
                    step, (algo_state, data_key), None, length=length
                )
                return algo_state, data_key, jax.tree.map(jnp.mean, metrics)

            if self.member_mode == "map":

                def all_members(algo_state, data_key, hp, data):
                    return jax.lax.map(lambda xs: one_member(*xs, data), (algo_state, data_key, hp))
            else:
                all_members = jax.vmap(one_member, in_axes=(0, 0, 0, None))
            self._chunks[length] = jax.jit(all_members, donate_argnums=(0, 1))
        return self._chunks[length]

    @property
    def member_mode(self) -> str:
        if self.members != "auto":
            return self.members
        return "map" if jax.default_backend() == "cpu" else "vmap"

    @staticmethod
    def _put(tree: Any, group: tuple[Any, slice]) -> Any:
        device, members = group
        return jax.device_put(jax.tree.map(lambda x: x[members], tree), device)

    def run(self, state: LoopState, length: int) -> tuple[LoopState, dict[str, np.ndarray]]:
        """``length`` updates of every member; returns the new state and per-member chunk means."""
        fn = self._chunk_fn(length)
        tree = (state.algo_state, state.data_key)
        if len(self._groups) == 1:  # the whole state already is the group: no copies
            tree = jax.device_put(tree, self._groups[0][0])
            outs = [fn(*tree, self._device_hp[0], self.device_data[0])]
        else:
            # Cut every group out before dispatching any chunk: a slice taken after group 0's
            # chunk was dispatched would queue behind it on device 0 and serialise the groups.
            parts = [self._put(tree, group) for group in self._groups]
            outs = [
                fn(*part, hp, data)
                for part, hp, data in zip(parts, self._device_hp, self.device_data, strict=True)
            ]
        home = self._groups[0][0]
        algo_state, data_key, metrics = jax.tree.map(
            lambda *xs: xs[0] if len(xs) == 1 else jnp.concatenate(jax.device_put(xs, home)),
            *outs,
        )
        return LoopState(algo_state, data_key), {k: np.asarray(v) for k, v in metrics.items()}

    def policy_params(self, state: LoopState) -> Any:
        return self.algo.policy_params(state.algo_state)

    def act_fn(self, deterministic: bool = True) -> Callable[[Any, Any, Any], Any]:
        """``(params, obs, key) -> environment action`` of one member."""
        if self.algo.act is not None:
            return partial(self.algo.act, self.config, deterministic=deterministic)
        return partial(act, self.config.policy, deterministic=deterministic)
