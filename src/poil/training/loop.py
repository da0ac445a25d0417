"""One fused training loop for every algorithm.

The dataset lives on the device. For each member (a seed x hyper-parameter setting), batches are
drawn with ``jax.random`` inside ``lax.scan`` over a chunk of updates; members are stacked on a
leading axis; the whole chunk is one ``jit`` call. The host only sees chunk means.

How the member axis runs (``members``): ``vmap`` batches the members' matmuls together, which is
what an accelerator wants; on a CPU, ``map`` (one member's whole chunk after another) keeps one
member's working set (~2 MB for a 2x256 policy with Adam) in cache, which measured ~9% more
member-steps/s at 28 members (``benchmarks/RESULTS.md``), and runs each member through the same
one-member program (``OneByOne``), so a member's numbers do not depend on how many members
train beside it or on how many devices they are split across.

Randomness: member keys come from the seed alone (``PRNGKey(seed)``; ``fold_in`` 0 for the
algorithm's state, 1 for batch sampling), so a member with seed s starts and samples identically
whatever grid it is trained in (common random numbers across hyper-parameters).

Several devices (``poil.devices`` makes one CPU device per core): the members' work is split
evenly across them by McNaughton's wrap-around rule (``wrap_schedule``): the members' chunks
laid end to end are cut into equal segments, one per device, so a member may run its first
steps at the start of one device's queue and its last steps at the end of the previous one's
(27 members on two devices run 13.5 each, where whole members would keep one device idle for a
14th of the time; 3 members run 1.5 each instead of 2 and 1). Each device's calls are
dispatched asynchronously, so the devices run at the same time. The state the caller sees (and
checkpoints) is in member order and never depends on the device count.
"""

from __future__ import annotations

import hashlib
import io
import itertools
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from poil.algos.base import Algorithm
from poil.io import atomic_write_bytes
from poil.types import DataStats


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


class OneByOne:
    """``program`` (members stacked on the leading axis of its first three arguments) called once
    per member, on one-member slices, and the results joined: every member runs the very same
    compiled program, whatever the number of members beside it. XLA may compile a loop over
    several members differently from a loop over one (JAX 0.12's does; 0.10's did not), and a
    member's last bits would then depend on how many members share its device."""

    def __init__(self, program: Any) -> None:
        self.program = program

    @staticmethod
    @jax.jit
    def _join(parts: list[Any]) -> Any:
        return jax.tree.map(lambda *xs: jnp.concatenate(xs), *parts)

    @staticmethod
    @jax.jit
    def _split(tree: Any) -> list[Any]:
        n = jax.tree.leaves(tree)[0].shape[0]
        return [jax.tree.map(lambda x, i=i: x[i : i + 1], tree) for i in range(n)]

    def __call__(self, algo_state: Any, data_key: Any, hp: Any, data: Any) -> Any:
        if jax.tree.leaves(data_key)[0].shape[0] == 1:
            return self.program(algo_state, data_key, hp, data)
        parts = self._split((algo_state, data_key, hp))
        return self._join([self.program(*part, data) for part in parts])

    def lower(self, *args: Any) -> Any:
        """The one-member program's lowering (a one-member chunk is that program)."""
        return self.program.lower(*args)


def member_devices(members: int, devices: Sequence[Any] | None = None) -> list[Any]:
    """The devices ``members`` members train on: ``devices`` (default: every local device of
    the default backend), at most one per member."""
    return list(devices or jax.local_devices())[: max(members, 1)]


class DevicePlan(NamedTuple):
    """One device's work in a chunk of ``length`` updates: the first ``head[1]`` updates of
    member ``head[0]``, then every member of ``whole``, then the last ``tail[1]`` updates of
    member ``tail[0]`` (whose first updates are the next device's head)."""

    head: tuple[int, int] | None
    whole: slice
    tail: tuple[int, int] | None


def wrap_schedule(members: int, devices: int, length: int) -> list[DevicePlan]:
    """McNaughton's wrap-around rule for ``members`` chunks of ``length`` updates on
    ``devices`` (at most ``members``) devices: every device gets the same number of updates, to
    within one. A member cut in two runs its head at the start of device k + 1's segment and
    its tail at the end of device k's; since a segment is at least one chunk long, the head
    has finished before the tail starts."""
    if not 1 <= devices <= max(members, 1):
        raise ValueError(f"wrap_schedule: need 1 <= devices <= members, got {devices}, {members}")
    total = members * length
    bounds = [k * total // devices for k in range(devices + 1)]
    plans = []
    for lo, hi in itertools.pairwise(bounds):
        first, first_offset = divmod(lo, length)
        last, last_offset = divmod(hi, length)
        head = (first, length - first_offset) if first_offset else None
        tail = (last, last_offset) if last_offset else None
        plans.append(DevicePlan(head, slice(first + bool(first_offset), last), tail))
    return plans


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
        self.prepare_s: float | None = None
        """Seconds ``prepare`` took here (None: nothing to prepare, or read from the cache)."""
        if self.algo.prepare is not None:
            extra, aux = self._prepared()
            self.data = {**self.data, **extra}
            self.stats = self.stats._replace(aux=aux)
        self._devices = member_devices(len(self.seeds), self.devices)
        self.device_data = [
            {f: jax.device_put(jnp.asarray(self.data[f]), d) for f in self.algo.batch_fields}
            for d in self._devices
        ]
        """The batch fields, one copy on each device."""
        self.num_rows = int(next(iter(self.device_data[0].values())).shape[0])
        self._device_hp: dict[tuple[int, int, int], Any] = {}
        self._chunks: dict[int, Any] = {}

    def _prepared(self) -> tuple[dict[str, np.ndarray], Any]:
        path = self.prepare_cache
        if path is None:  # nothing to cache: do not hash the data either
            return self._timed_prepare()
        digest = _data_digest(self.data, repr(self.config))
        if path.exists():
            with np.load(path) as f:
                if str(f["digest"]) == digest:
                    extra = {k[6:]: f[k] for k in f.files if k.startswith("extra/")}
                    aux = {k[4:]: f[k] for k in f.files if k.startswith("aux/")}
                    return extra, aux
        extra, aux = self._timed_prepare()
        if isinstance(aux, dict):
            arrays = {f"extra/{k}": v for k, v in extra.items()}
            arrays.update({f"aux/{k}": np.asarray(v) for k, v in aux.items()})
            buffer = io.BytesIO()
            np.savez(buffer, digest=np.array(digest), **arrays)
            atomic_write_bytes(path, buffer.getvalue())
        return extra, aux

    def _timed_prepare(self) -> tuple[dict[str, np.ndarray], Any]:
        t0 = time.perf_counter()
        out = self.algo.prepare(self.config, self.data)
        self.prepare_s = time.perf_counter() - t0
        return out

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

                self._chunks[length] = OneByOne(jax.jit(all_members, donate_argnums=(0, 1)))
            else:
                all_members = jax.vmap(one_member, in_axes=(0, 0, 0, None))
                self._chunks[length] = jax.jit(all_members, donate_argnums=(0, 1))
        return self._chunks[length]

    @property
    def member_mode(self) -> str:
        if self.members != "auto":
            return self.members
        return "map" if jax.default_backend() == "cpu" else "vmap"

    def _hp_on(self, device: int, members: slice) -> Any:
        key = (device, members.start, members.stop)
        if key not in self._device_hp:
            hp = jax.tree.map(lambda x: x[members], self.hp)
            self._device_hp[key] = jax.device_put(hp, self._devices[device])
        return self._device_hp[key]

    def _call(self, device: int, members: slice, length: int, tree: Any) -> Any:
        fn = self._chunk_fn(length)
        tree = jax.device_put(tree, self._devices[device])
        return fn(*tree, self._hp_on(device, members), self.device_data[device])

    def run(self, state: LoopState, length: int) -> tuple[LoopState, dict[str, np.ndarray]]:
        """``length`` updates of every member; returns the new state and per-member chunk means."""
        tree = (state.algo_state, state.data_key)
        n = self.num_members
        if len(self._devices) == 1:  # the whole state already is the device's: no copies
            algo_state, data_key, metrics = self._call(0, slice(0, n), length, tree)
            return LoopState(algo_state, data_key), {k: np.asarray(v) for k, v in metrics.items()}

        def cut(members: slice) -> Any:
            return jax.tree.map(lambda x: x[members], tree)

        plans = wrap_schedule(n, len(self._devices), length)
        one = [slice(p.head[0], p.head[0] + 1) if p.head else None for p in plans]
        # Every input is cut out before any chunk is dispatched (a slice taken after device 0's
        # chunk was queued would wait behind it and serialise the devices), and no result is
        # awaited before the last call is dispatched. Heads go first, the tails (which continue
        # the next device's heads) last.
        head_in = [None if m is None else cut(m) for m in one]
        whole_in = [cut(p.whole) for p in plans]
        heads = {
            p.head[0]: self._call(d, one[d], p.head[1], head_in[d])
            for d, p in enumerate(plans)
            if p.head
        }
        outs = {
            p.whole.start: self._call(d, p.whole, length, whole_in[d])
            for d, p in enumerate(plans)
            if p.whole.stop > p.whole.start
        }
        tails = {}
        for d, p in enumerate(plans):
            if p.tail:
                member, steps = p.tail
                tail = self._call(d, slice(member, member + 1), steps, heads[member][:2])
                tails[member] = (steps, tail)
        for member, (steps, (out_state, out_key, tail_metrics)) in tails.items():
            h = length - steps  # a chunk mean is the step-weighted mean of its two parts
            mean = jax.tree.map(
                lambda a, b, h=h, t=steps: (np.asarray(a) * h + np.asarray(b) * t) / (h + t),
                heads[member][2],
                tail_metrics,
            )
            outs[member] = (out_state, out_key, mean)
        home = self._devices[0]
        ordered = [outs[k] for k in sorted(outs)]
        algo_state, data_key = jax.tree.map(
            lambda *xs: jnp.concatenate(jax.device_put(xs, home)), *[o[:2] for o in ordered]
        )
        metrics = {
            k: np.concatenate([np.asarray(o[2][k], dtype=np.float32) for o in ordered])
            for k in ordered[0][2]
        }
        return LoopState(algo_state, data_key), metrics

    def policy_params(self, state: LoopState) -> Any:
        return self.algo.policy_params(state.algo_state)

    def act_fn(self, deterministic: bool = True) -> Callable[[Any, Any, Any], Any]:
        """``(params, obs, key) -> environment action`` of one member."""
        return self.algo.act_fn(self.config, deterministic)
