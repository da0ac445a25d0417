"""Memories for MCNN: a growing neural gas over expert observations, snapped to the data.

MCNN (Sridhar et al., ICLR 2024) builds its memories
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
for 1M Adroit transitions); here the same loop is compiled with numba over fixed-size arrays:
node weights, a live mask, and a bounded adjacency list of ``max_degree`` neighbour slots per
node with edge ages and reverse slot indices. (A ``lax.scan`` version was 10-100x slower: XLA on
the CPU copies the adjacency arrays on every sample.) The one departure: a node whose slots are
all taken when a new edge arrives drops its oldest edge (counted in ``GasResult.evictions``).
Speed without changing the result: the nodes are stored in blocks of nearby points and their
weights dimension-major with the dimensions in order of decreasing variance, so the distance
search can leave a block after a chunk of dimensions once its partial distances exceed the
runner-up's (a sum of squares only grows); ties still go to the lower neupy index (``rank``).
Measured on pen's 495k observations (D = 45, 49.5k nodes, one core, first 3000 samples):
205 us per sample against 830 for one full pass per sample, with the same nodes and edges
(``tests/algos/test_mcnn.py`` checks storage order against a direct implementation). The earlier
full-pass code let the compiler fuse the weight updates (fastmath); over a whole epoch of pen
those last-bit differences tip near-ties, so its memories differ from this code's, while the
nine one-demonstration sets of Table 1 come out identical.

Memories are then the dataset points nearest to the live nodes (``mems_obs/update_data.py``;
duplicates possible), and every training row gets its nearest memory, both by L2 distance on raw
observations, as in the official code.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
import numba
import numpy as np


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
    block: int = 64
    """Nodes whose distances are accumulated together (speed only: results do not depend on it)."""


@dataclass
class GasResult:
    weights: np.ndarray
    """(live nodes, D) node weights."""
    edges: np.ndarray
    """(E, 2) undirected edges between rows of ``weights``, i < j."""
    evictions: int


@numba.njit(cache=False)
def _connect(nbr, rev, age, a, b):
    """Edge a-b with age 0 (reset if it exists); returns how many old edges were evicted."""
    K = nbr.shape[1]
    for j in range(K):
        if nbr[a, j] == b:
            age[a, j] = 0
            age[b, rev[a, j]] = 0
            return 0
    evicted = 0
    slots = np.empty(2, np.int64)
    for side in range(2):
        node = a if side == 0 else b
        slot, oldest, oldest_age = -1, 0, -1
        for j in range(K):
            if nbr[node, j] < 0:
                slot = j
                break
            if age[node, j] > oldest_age:
                oldest, oldest_age = j, age[node, j]
        if slot < 0:  # all slots taken: drop the oldest edge at both ends
            slot = oldest
            nbr[nbr[node, slot], rev[node, slot]] = -1
            evicted += 1
        slots[side] = slot
    sa, sb = slots[0], slots[1]
    nbr[a, sa], rev[a, sa], age[a, sa] = b, sb, 0
    nbr[b, sb], rev[b, sb], age[b, sb] = a, sa, 0
    return evicted


@numba.njit(cache=False, fastmath=True)  # fastmath: lets the block minimum vectorise
def _two_nearest(wt, alive, rank, x, acc):
    """Winner and runner-up among live nodes for sample x: the two smallest (distance, rank).

    ``wt`` is (D, M), dimension-major, so a block of nodes accumulates its distances one
    dimension at a time over contiguous memory (vectorised across nodes; each node's own sum
    runs in dimension order). After each chunk of dimensions, a block whose partial sums all
    exceed the current runner-up's distance is left: its full distances can only be larger, so
    skipping it changes nothing and saves reading the rest of its weights. Dimensions come in
    order of decreasing variance and nodes in blocks of nearby points, which makes that common.
    """
    D, M = wt.shape
    B = acc.shape[0]
    chunk = 8
    w, s, d1, d2 = -1, -1, np.inf, np.inf
    for start in range(0, M, B):
        n = min(B, M - start)
        for i in range(n):
            acc[i] = 0.0
        pruned = False
        for k0 in range(0, D, chunk):
            for k in range(k0, min(k0 + chunk, D)):
                xk = x[k]
                row = wt[k, start : start + n]
                for i in range(n):
                    diff = row[i] - xk
                    acc[i] += diff * diff
            low = np.inf
            for i in range(n):
                low = min(low, acc[i])
            if low > d2:
                pruned = True
                break
        if pruned:
            continue
        for i in range(n):
            d, node = acc[i], start + i
            if d > d2 or not alive[node] or (d == d2 and rank[node] > rank[s]):
                continue
            if d < d1 or (d == d1 and rank[node] < rank[w]):
                s, d2, w, d1 = w, d1, node, d
            else:
                s, d2 = node, d
    return w, s, d1


@numba.njit(cache=False)
def _gas_epoch(
    wt,
    alive,
    rank,
    error,
    nbr,
    rev,
    age,
    samples,
    step,
    neighbour_step,
    max_edge_age,
    n_iter_before_neuron_added,
    split_decay,
    error_decay,
    block,
):
    """One pass over ``samples``; nodes are stored in any order, ``rank`` is each one's index
    in neupy's order (what ties go by)."""
    D, M = wt.shape
    K = nbr.shape[1]
    evicted, live = 0, M
    acc = np.empty(block, np.float32)
    for t in range(samples.shape[0]):
        x = samples[t]
        # 1. winner and runner-up
        w, s, d1 = _two_nearest(wt, alive, rank, x, acc)
        error[w] += np.sqrt(d1)
        for k in range(D):
            wt[k, w] += step * (x[k] - wt[k, w])
        # 2. connect winner and runner-up
        evicted += _connect(nbr, rev, age, w, s)
        # 3. the winner's edges: prune the old ones (and nodes left without edges), age and
        # pull the others
        for j in range(K):
            v = nbr[w, j]
            if v < 0:
                continue
            back = rev[w, j]
            if age[w, j] >= max_edge_age:
                nbr[w, j] = -1
                nbr[v, back] = -1
                isolated = True
                for jj in range(K):
                    if nbr[v, jj] >= 0:
                        isolated = False
                        break
                if isolated:
                    alive[v] = False
                    live -= 1
            else:
                age[w, j] += 1
                age[v, back] += 1
                for k in range(D):
                    wt[k, v] += neighbour_step * (x[k] - wt[k, v])
        # 4. insert a node between the node of largest error and its worst neighbour, in the
        # free slot of lowest rank
        if (t + 1) % n_iter_before_neuron_added == 0 and live < M:
            q, eq, r = -1, -np.inf, -1
            for i in range(M):
                if alive[i]:
                    if error[i] > eq or (error[i] == eq and rank[i] < rank[q]):
                        q, eq = i, error[i]
                elif r < 0 or rank[i] < rank[r]:
                    r = i
            sf, ef = -1, -np.inf
            for j in range(K):
                v = nbr[q, j]
                if v >= 0 and error[v] > ef:
                    sf, ef = j, error[v]
            if sf >= 0:  # a node of largest error with no edge cannot split (neupy raises)
                f = nbr[q, sf]
                error[q] *= split_decay
                error[f] *= split_decay
                for k in range(D):
                    wt[k, r] = 0.5 * (wt[k, q] + wt[k, f])
                alive[r] = True
                live += 1
                error[r] = 0.0
                for j in range(K):
                    nbr[r, j] = -1
                nbr[f, rev[q, sf]] = -1
                nbr[q, sf] = -1
                evicted += _connect(nbr, rev, age, q, r)
                evicted += _connect(nbr, rev, age, f, r)
        # 5. decay every error
        for i in range(M):
            error[i] *= error_decay
    return evicted


def _block_order(points: np.ndarray, leaf: int) -> np.ndarray:
    """A permutation that puts nearby points in the same consecutive blocks of ``leaf``: k-d
    splits at the median of the widest dimension, down to leaves of ``leaf`` points."""
    order, pending = [], [np.arange(len(points))]
    while pending:
        ids = pending.pop()
        if len(ids) <= leaf:
            order.append(ids)
            continue
        p = points[ids]
        ids = ids[np.argsort(p[:, np.argmax(p.max(0) - p.min(0))], kind="stable")]
        half = max(len(ids) // 2 // leaf, 1) * leaf  # left halves are whole blocks
        pending += [ids[half:], ids[:half]]
    return np.concatenate(order)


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
    # Stored order (speed only): nodes in blocks of nearby points, dimensions by variance.
    slot_rank = _block_order(start, cfg.block)
    dims = np.argsort(-obs.var(axis=0), kind="stable")
    weights_t = np.ascontiguousarray(start[slot_rank][:, dims].T)  # float32: half the bytes
    alive = np.ones(num_nodes, np.bool_)
    error = np.zeros(num_nodes)
    nbr = np.full((num_nodes, cfg.max_degree), -1, np.int64)
    rev = np.zeros_like(nbr)
    age = np.zeros_like(nbr)
    evictions = _gas_epoch(
        weights_t,
        alive,
        slot_rank,
        error,
        nbr,
        rev,
        age,
        np.ascontiguousarray(samples[:, dims]),
        cfg.step,
        cfg.neighbour_step,
        cfg.max_edge_age,
        cfg.n_iter_before_neuron_added,
        cfg.after_split_error_decay_rate,
        cfg.error_decay_rate,
        cfg.block,
    )
    live = np.flatnonzero(alive)
    live = live[np.argsort(slot_rank[live])]  # back to neupy's node order
    renumber = np.full(num_nodes, -1)
    renumber[live] = np.arange(len(live))
    i, k = np.nonzero(nbr[live] >= 0)
    a, b = live[i], nbr[live][i, k]
    pairs = np.stack([renumber[a], renumber[b]], axis=1)
    pairs = np.unique(pairs[pairs[:, 0] < pairs[:, 1]], axis=0)
    weights = np.empty((len(live), obs.shape[1]), np.float32)
    weights[:, dims] = weights_t[:, live].T
    return GasResult(weights, pairs.reshape(-1, 2), int(evictions))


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
    queries: np.ndarray, points: np.ndarray, query_block: int = 1024, point_block: int = 2048
) -> np.ndarray:
    """Index of the nearest point (L2) for every query, in blocks that bound the memory used
    (ties: the lower index). The block sizes change the speed, not the indices: 50k pen queries
    against 20k points took 4.7 s on one core with point blocks of 2048, 6.6 s with 8192."""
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
