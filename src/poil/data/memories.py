"""Memories for MCNN: a growing neural gas over expert observations, snapped to the data.

MCNN (Sridhar et al., ICLR 2024; ``../shared/notes/baselines.md`` section 4.1) builds its memories
with neupy 0.6.5's ``GrowingNeuralGas`` (``mems_obs/neural_gas_helpers.py``): one epoch over the
shuffled raw observations, ``n_start_nodes = max_nodes = M`` nodes started at data points drawn
with replacement, and neupy's defaults otherwise. Per sample x, with Euclidean distances:

1. winner w and runner-up s = the two nearest live nodes; error[w] += ||x - W_w||;
   W_w += step (x - W_w);
2. connect w and s (a new edge, or the existing one's age reset to 0);
3. for every edge (w, v): if its age >= max_edge_age, remove it, and delete v if it has no edge
   left; otherwise age += 1 and W_v += neighbour_step (x - W_v);
4. every n_iter_before_neuron_added samples, if fewer than M nodes live, insert a node halfway
   between the node of largest error q and its neighbour of largest error f (both errors halved,
   edge q-f replaced by q-r and f-r);
5. every error *= error_decay_rate.

neupy does this in a Python loop over samples with a full distance computation each time (hours
for 1M Adroit transitions); here it is one ``lax.scan`` with fixed-size arrays: node weights, a
live mask, and a bounded adjacency list of ``max_degree`` neighbour slots per node with edge ages
and reverse slot indices. The one departure: a node whose slots are all taken when a new edge
arrives drops its oldest edge (counted in ``GasResult.evictions``; 0 in the runs we checked,
since ageing keeps degrees far below the bound).

Memories are then the dataset points nearest to the live nodes (``mems_obs/update_data.py``;
duplicates possible), and every training row gets its nearest memory, both by L2 distance on raw
observations, as in the official code.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct


@dataclass(frozen=True)
class GasConfig:
    """neupy 0.6.5 ``GrowingNeuralGas`` defaults (the MCNN helper forwards none of its own)."""

    step: float = 0.2
    neighbour_step: float = 0.05
    max_edge_age: int = 100
    n_iter_before_neuron_added: int = 1000
    after_split_error_decay_rate: float = 0.5
    error_decay_rate: float = 0.995
    max_degree: int = 32
    """Neighbour slots per node (poil's bound; see the module docstring)."""


@struct.dataclass
class Gas:
    weights: jnp.ndarray  # (M, D)
    alive: jnp.ndarray  # (M,) bool
    error: jnp.ndarray  # (M,)
    nbr: jnp.ndarray  # (M, K) neighbour index, -1 for an empty slot
    rev: jnp.ndarray  # (M, K) the slot of this edge in the neighbour's list
    age: jnp.ndarray  # (M, K) edge age
    updates: jnp.ndarray
    evictions: jnp.ndarray


@dataclass
class GasResult:
    weights: np.ndarray
    """(live nodes, D) node weights."""
    edges: np.ndarray
    """(E, 2) undirected edges between rows of ``weights``, i < j."""
    evictions: int


# The arrays carry one scratch row after the M nodes: a write that must not happen goes there.
# All writes to one array in one phase go through a single scatter: chains of single-element
# updates, a lax.cond, or a bounds-checked scatter would each make XLA rewrite or copy the whole
# (M, D) and (M, K) arrays on every sample (measured: 10 ms instead of 0.1 ms per sample).
_IN_BOUNDS = "promise_in_bounds"


def _scratch(g: Gas) -> int:
    return g.alive.shape[0] - 1


def _put(array: jnp.ndarray, rows, cols, values) -> jnp.ndarray:
    """One scatter writing ``values`` at (rows, cols) (rows alone for a 1-D array)."""
    rows, values = jnp.stack(rows), jnp.stack(values)
    if cols is None:
        return array.at[rows].set(values, mode=_IN_BOUNDS)
    return array.at[rows, jnp.stack(cols)].set(values, mode=_IN_BOUNDS)


def _connect(g: Gas, a, b, when=True) -> Gas:
    """If ``when``: add edge a-b with age 0, or reset its age if it exists. A full slot list
    gives up its oldest edge (both ends)."""
    S = _scratch(g)
    row_a, row_b = g.nbr[a], g.nbr[b]
    hit = row_a == b
    exists = hit.any()
    s_hit = jnp.argmax(hit)

    def new_slot(node, row):
        free = row < 0
        oldest = jnp.argmax(jnp.where(free, -1, g.age[node]))
        slot = jnp.where(free.any(), jnp.argmax(free), oldest)
        evict = when & ~exists & ~free.any()
        # the far end of an evicted edge: (its row, its slot), or the scratch row
        return slot, evict, jnp.where(evict, row[slot], S), g.rev[node, slot]

    sa, evict_a, far_a, back_a = new_slot(a, row_a)
    sb, evict_b, far_b, back_b = new_slot(b, row_b)
    slot_a = jnp.where(exists, s_hit, sa)
    slot_b = jnp.where(exists, g.rev[a, s_hit], sb)
    at_a, at_b = jnp.where(when, a, S), jnp.where(when, b, S)
    rows, cols = (far_a, far_b, at_a, at_b), (back_a, back_b, slot_a, slot_b)
    nbr = _put(g.nbr, rows, cols, (-1, -1, b, a))
    rev = _put(g.rev, (at_a, at_b), (slot_a, slot_b), (slot_b, slot_a))
    age = _put(g.age, (at_a, at_b), (slot_a, slot_b), (0, 0))
    return g.replace(nbr=nbr, rev=rev, age=age, evictions=g.evictions + evict_a + evict_b)


def _insert_node(cfg: GasConfig, g: Gas, due) -> Gas:
    """If ``due``: split the edge between the node of largest error and its worst neighbour."""
    S = _scratch(g)
    q = jnp.argmax(jnp.where(g.alive, g.error, -jnp.inf))
    row = g.nbr[q]
    valid = row >= 0
    sf = jnp.argmax(jnp.where(valid, g.error[jnp.where(valid, row, S)], -jnp.inf))
    f, f_slot = row[sf], g.rev[q, sf]
    r = jnp.argmax(~g.alive[:S])
    do = due & valid.any()  # a node of largest error with no edge cannot split (neupy raises)
    at = lambda i: jnp.where(do, i, S)  # noqa: E731
    decay = cfg.after_split_error_decay_rate
    g = g.replace(
        weights=g.weights.at[at(r)].set(0.5 * (g.weights[q] + g.weights[f]), mode=_IN_BOUNDS),
        alive=g.alive.at[at(r)].set(True, mode=_IN_BOUNDS),
        error=_put(
            g.error, (at(q), at(f), at(r)), None, (g.error[q] * decay, g.error[f] * decay, 0.0)
        ),
        nbr=_put(g.nbr, (at(q), at(f)), (sf, f_slot), (-1, -1)),
    )
    return _connect(_connect(g, q, r, do), f, r, do)


def _first_min(values: jnp.ndarray) -> jnp.ndarray:
    """argmin as two plain reductions (XLA's CPU argmin and top_k are far slower)."""
    index = jnp.arange(values.shape[0], dtype=jnp.int32)
    return jnp.min(jnp.where(values == jnp.min(values), index, values.shape[0]))


def _sample_step(cfg: GasConfig, g: Gas, x: jnp.ndarray) -> tuple[Gas, None]:
    S = _scratch(g)
    K = g.nbr.shape[1]
    # ||W - x||^2 up to ||x||^2 (the same for every node): one matrix-vector product.
    score = jnp.where(g.alive, jnp.sum(g.weights**2, axis=-1) - 2.0 * (g.weights @ x), jnp.inf)
    w = _first_min(score)
    s = _first_min(score.at[w].set(jnp.inf, mode=_IN_BOUNDS))
    winner = g.weights[w]
    g = g.replace(error=g.error.at[w].add(jnp.linalg.norm(x - winner), mode=_IN_BOUNDS))
    g = _connect(g, w, s)

    # The winner's edges (the new one included): prune the old ones, age and pull the others.
    row, ages, rev = g.nbr[w], g.age[w], g.rev[w]
    valid = row >= 0
    remove = valid & (ages >= cfg.max_edge_age)
    keep = valid & ~remove
    safe = jnp.where(valid, row, S)
    own = jnp.full(K, w)
    slots = jnp.arange(K)
    both_rows = jnp.concatenate([own, jnp.where(keep, safe, S)])
    age = g.age.at[both_rows, jnp.concatenate([slots, rev])].set(
        jnp.concatenate([jnp.where(keep, ages + 1, ages), ages + 1]), mode=_IN_BOUNDS
    )
    both_rows = jnp.concatenate([own, jnp.where(remove, safe, S)])
    nbr = g.nbr.at[both_rows, jnp.concatenate([slots, rev])].set(
        jnp.concatenate([jnp.where(remove, -1, row), jnp.full(K, -1)]), mode=_IN_BOUNDS
    )
    pull = jnp.where(keep[:, None], cfg.neighbour_step * (x - g.weights[safe]), 0.0)
    weights = g.weights.at[jnp.concatenate([w[None], safe])].add(
        jnp.concatenate([(cfg.step * (x - winner))[None], pull]), mode=_IN_BOUNDS
    )
    orphaned = remove & ~jnp.any(nbr[safe] >= 0, axis=-1)
    alive = g.alive.at[jnp.where(orphaned, safe, S)].set(False, mode=_IN_BOUNDS)
    g = g.replace(weights=weights, age=age, nbr=nbr, alive=alive, updates=g.updates + 1)

    due = (g.updates % cfg.n_iter_before_neuron_added == 0) & (g.alive[:S].sum() < S)
    g = _insert_node(cfg, g, due)
    alive = g.alive.at[S].set(False, mode=_IN_BOUNDS)  # the scratch row is never a node
    return g.replace(error=g.error * cfg.error_decay_rate, alive=alive), None


@partial(jax.jit, static_argnums=0)
def _run_gas(cfg: GasConfig, start: jnp.ndarray, samples: jnp.ndarray) -> Gas:
    M, K = start.shape[0], cfg.max_degree
    rows = M + 1  # the nodes and the scratch row
    g = Gas(
        jnp.concatenate([start, jnp.zeros((1, start.shape[1]), start.dtype)]),
        jnp.ones(rows, bool).at[M].set(False),
        jnp.zeros(rows),
        jnp.full((rows, K), -1, jnp.int32),
        jnp.zeros((rows, K), jnp.int32),
        jnp.zeros((rows, K), jnp.int32),
        jnp.zeros((), jnp.int32),
        jnp.zeros((), jnp.int32),
    )
    g, _ = jax.lax.scan(partial(_sample_step, cfg), g, samples)
    return g


def growing_neural_gas(
    observations: np.ndarray, num_nodes: int, seed: int, cfg: GasConfig = GasConfig()
) -> GasResult:
    """One epoch of neupy-semantics GNG with ``n_start_nodes = max_nodes = num_nodes``."""
    obs = np.asarray(observations, np.float32)
    if obs.ndim != 2 or len(obs) < 2:
        raise ValueError(f"growing_neural_gas: expected (N >= 2, D) observations, got {obs.shape}")
    if not num_nodes >= 2:
        raise ValueError(f"growing_neural_gas: expected at least 2 nodes, got {num_nodes}")
    rng = np.random.default_rng(seed)
    start = obs[rng.choice(len(obs), num_nodes)]  # neupy samples start nodes with replacement
    samples = obs[rng.permutation(len(obs))]
    g = jax.device_get(_run_gas(cfg, jnp.asarray(start), jnp.asarray(samples)))
    live = np.flatnonzero(g.alive[:num_nodes])
    renumber = np.full(num_nodes, -1)
    renumber[live] = np.arange(len(live))
    i, k = np.nonzero(g.nbr[live] >= 0)
    a, b = live[i], g.nbr[live][i, k]
    pairs = np.stack([renumber[a], renumber[b]], axis=1)
    pairs = np.unique(pairs[pairs[:, 0] < pairs[:, 1]], axis=0)
    return GasResult(g.weights[live], pairs.reshape(-1, 2), int(g.evictions))


@partial(jax.jit, static_argnums=2)
def _nearest_block(queries: jnp.ndarray, points: jnp.ndarray, block: int) -> jnp.ndarray:
    """argmin_j ||q_i - p_j||^2 for a block of queries, scanning the points in blocks."""
    p = points.reshape(-1, block, points.shape[-1])
    q_sq = jnp.sum(queries**2, axis=-1, keepdims=True)

    def scan_block(carry, xs):
        best_d, best_i = carry
        pts, offset = xs
        d = q_sq - 2.0 * queries @ pts.T + jnp.sum(pts**2, axis=-1)
        i = jnp.argmin(d, axis=-1)
        dmin = jnp.take_along_axis(d, i[:, None], axis=-1)[:, 0]
        better = dmin < best_d
        return (jnp.where(better, dmin, best_d), jnp.where(better, i + offset, best_i)), None

    init = (jnp.full(queries.shape[0], jnp.inf), jnp.zeros(queries.shape[0], jnp.int32))
    offsets = jnp.arange(p.shape[0], dtype=jnp.int32) * block
    (_, best), _ = jax.lax.scan(scan_block, init, (p, offsets))
    return best


def nearest_index(
    queries: np.ndarray, points: np.ndarray, query_block: int = 1024, point_block: int = 8192
) -> np.ndarray:
    """Index of the nearest point (L2) for every query, in blocks that bound the memory used."""
    queries = np.asarray(queries, np.float32)
    points = np.asarray(points, np.float32)
    point_block = min(point_block, len(points))
    pad_p = -len(points) % point_block
    # Padding points sit far away so that no query picks them.
    far = np.full((pad_p, points.shape[1]), np.float32(1e18))
    padded_points = jnp.asarray(np.concatenate([points, far]))
    query_block = min(query_block, len(queries))
    out = np.empty(len(queries), np.int64)
    for start in range(0, len(queries), query_block):
        q = queries[start : start + query_block]
        n = len(q)
        if n < query_block:
            q = np.concatenate([q, np.zeros((query_block - n, q.shape[1]), np.float32)])
        out[start : start + n] = np.asarray(
            _nearest_block(jnp.asarray(q), padded_points, point_block)
        )[:n]
    return out


@dataclass
class Memories:
    """MCNN's memories and each training row's nearest memory."""

    observations: np.ndarray  # (M, D) raw observations of the memory points
    actions: np.ndarray  # (M, A)
    data_index: np.ndarray  # (M,) row of the dataset each memory is
    row_memory: np.ndarray  # (N,) nearest memory of every dataset row
    gas: GasResult


def build_memories(
    observations: np.ndarray, actions: np.ndarray, fraction: float, seed: int
) -> Memories:
    """GNG with M = int(fraction * N) nodes, snapped to the data; nearest memory of each row."""
    n = len(observations)
    num_nodes = max(int(fraction * n), 2)
    gas = growing_neural_gas(observations, num_nodes, seed)
    data_index = nearest_index(gas.weights, observations)
    mem_obs = np.asarray(observations, np.float32)[data_index]
    row_memory = nearest_index(observations, mem_obs)
    return Memories(
        mem_obs, np.asarray(actions, np.float32)[data_index], data_index, row_memory, gas
    )
