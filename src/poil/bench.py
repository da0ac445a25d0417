"""``poil bench``: training and evaluation throughput on this machine, against its limits.

Everything is measured in one process tree, at the same time, so ratios are meaningful:

* training: POIL (obs 17, act 6, batch 256, 2x256 policy) for 1, 3 and 27 members, steps/s per
  member and aggregate member-steps/s after compilation (compile time apart), members split
  across the CPU devices as in training (``poil.devices``);
* the float32 matmul roofline: GFLOP/s of a large matmul, and the FLOPs of one POIL step from
  XLA's cost analysis, so throughput is also a fraction of that roofline;
* evaluation: HalfCheetah-v5 environment steps/s with 27 members x 10 episodes through poil's
  evaluator (batched stepping, ``poil.evaluate.mujoco_batch``), against a plain loop (one env,
  one policy call per step) and bare stepping;
* peak resident memory;
* the eager-PyTorch peer (``../shared/bench/peer_torch_poil.py``) when torch is importable.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from poil.algos import get_algorithm
from poil.algos.base import DataStats
from poil.nets.policy import PolicySpec, act, init_policy
from poil.train.loop import Trainer, member_devices

OBS, ACT, BATCH = 17, 6, 256


def matmul_gflops(n: int = 2048, seconds: float = 2.0) -> float:
    a = jnp.ones((n, n), jnp.float32)
    f = jax.jit(lambda x: x @ x)
    f(a).block_until_ready()
    reps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        out = f(a)
        reps += 1
    out.block_until_ready()
    return 2 * n**3 * reps / (time.perf_counter() - t0) / 1e9


def synthetic_trainer(
    members: int,
    *,
    algo: str = "poil",
    obs: int = OBS,
    act: int = ACT,
    batch: int = BATCH,
    rows: int = 1000,
) -> Trainer:
    """A trainer of ``members`` default-hyper-parameter members on random expert data (every
    field an algorithm may train on: transitions for the value-based ones)."""
    entry = get_algorithm(algo)
    rng = np.random.default_rng(0)
    data = {
        "observations": rng.normal(size=(rows, obs)).astype(np.float32),
        "actions": rng.uniform(-1, 1, (rows, act)).astype(np.float32),
        "next_observations": rng.normal(size=(rows, obs)).astype(np.float32),
        "terminations": np.zeros(rows, np.float32),
    }
    stats = DataStats(jnp.zeros(obs), jnp.ones(obs), -jnp.ones(act), jnp.ones(act))
    return Trainer(
        entry,
        entry.make_config(PolicySpec(obs, act)),
        [entry.default_hparams()] * members,
        list(range(members)),
        data,
        stats,
        batch,
    )


def step_flops(**shape: Any) -> float:
    """FLOPs of one update of one member (POIL at the bench's shapes unless ``shape`` says
    otherwise: ``synthetic_trainer``'s keywords), from XLA's cost analysis of a 1-step chunk."""
    trainer = synthetic_trainer(1, **shape)
    state = trainer.init()
    fn = trainer._chunk_fn(1)
    args = (state.algo_state, state.data_key, trainer.hp, trainer.device_data[0])
    compiled = fn.lower(*args).compile()
    cost = compiled.cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost
    return float(cost["flops"])


def train_throughput(
    members: int, chunk: int = 1000, repeats: int = 2, warmup: int = 1, **shape: Any
) -> dict[str, float]:
    """Steady-state steps/s (mean of ``repeats`` chunks after compilation and ``warmup``
    untimed chunks), and the compile time apart. The first chunk after compilation runs
    3-5% slower than the ones after it (measured: 27 members 574 member-steps/s, then 591-600);
    a 100k-step run is a hundred chunks, so the steady state is its rate."""
    trainer = synthetic_trainer(members, **shape)
    state = trainer.init()
    t0 = time.perf_counter()
    state, _ = trainer.run(state, chunk)
    first = time.perf_counter() - t0
    for _ in range(warmup):
        state, _ = trainer.run(state, chunk)
    t0 = time.perf_counter()
    for _ in range(repeats):
        state, _ = trainer.run(state, chunk)
    per_chunk = (time.perf_counter() - t0) / repeats
    return {
        "members": members,
        "devices": len(member_devices(members)),
        "steps_per_s_per_member": chunk / per_chunk,
        "member_steps_per_s": chunk * members / per_chunk,
        "compile_s": max(first - per_chunk, 0.0),
    }


def eval_throughput(members: int = 27, episodes: int = 10) -> dict[str, float]:
    from poil.evaluate.rollout import Evaluator
    from poil.tasks import get_task

    task = get_task("halfcheetah")
    spec = PolicySpec(OBS, ACT)
    keys = jax.random.split(jax.random.PRNGKey(0), members)
    params = jax.vmap(lambda k: init_policy(k, spec))(keys)
    evaluator = Evaluator(task, spec, members, episodes)
    evaluator(params)  # compile
    t0 = time.perf_counter()
    result = evaluator(params)
    dt = time.perf_counter() - t0
    evaluator.close()
    batched = float(result.lengths.sum()) / dt

    env = task.make_env()
    one = jax.tree.map(lambda x: x[0], params)
    policy = jax.jit(lambda p, o: act(spec, p, o))
    obs, _ = env.reset(seed=0)
    policy(one, obs.astype(np.float32)).block_until_ready()
    n = 5000
    t0 = time.perf_counter()
    for _ in range(n):
        obs, _, terminated, truncated, _ = env.step(np.asarray(policy(one, obs.astype(np.float32))))
        if terminated or truncated:
            obs, _ = env.reset()
    plain = n / (time.perf_counter() - t0)
    actions = np.random.default_rng(0).uniform(-1, 1, (n, ACT)).astype(np.float32)
    env.reset(seed=0)
    t0 = time.perf_counter()
    for i in range(n):
        _, _, terminated, truncated, _ = env.step(actions[i])
        if terminated or truncated:
            env.reset()
    bare = n / (time.perf_counter() - t0)
    env.close()
    return {
        "eval_env_steps_per_s": batched,
        "eval_plain_loop_env_steps_per_s": plain,
        "eval_bare_env_steps_per_s": bare,
    }


def peer_throughput(peer: Path, steps: int = 2000) -> dict[str, float | None]:
    """The torch peer: one process with two threads, and two one-thread processes at once."""
    try:
        import torch  # noqa: F401
    except ImportError:
        return {"peer_steps_per_s": None, "peer_best_aggregate_steps_per_s": None}

    def launch(threads: int) -> subprocess.Popen:
        args = [sys.executable, str(peer), "--steps", str(steps), "--obs", str(OBS)]
        args += ["--act", str(ACT), "--batch", str(BATCH), "--threads", str(threads)]
        return subprocess.Popen(args, stdout=subprocess.PIPE, text=True)

    def rate(proc: subprocess.Popen) -> float:
        out, _ = proc.communicate()
        return float(out.strip().split()[-1])

    single = rate(launch(2))
    pair = [launch(1), launch(1)]
    aggregate = sum(rate(p) for p in pair)
    return {"peer_steps_per_s": single, "peer_best_aggregate_steps_per_s": max(single, aggregate)}


def run_bench(peer: Path | None = None, members: tuple[int, ...] = (1, 3, 27)) -> dict[str, Any]:
    gflops = matmul_gflops()
    flops = step_flops()
    train = {m: train_throughput(m) for m in members}
    result: dict[str, Any] = {
        "device": jax.devices()[0].device_kind,
        "cpu_count": os.cpu_count(),
        "cpu_devices": jax.local_device_count(),
        "matmul_gflops": gflops,
        "poil_step_mflops": flops / 1e6,
        "train": list(train.values()),
        "train_steps_per_s": train[members[0]]["steps_per_s_per_member"],
        "train_member_steps_per_s": train[members[-1]]["member_steps_per_s"],
        "roofline_fraction": train[members[-1]]["member_steps_per_s"] * flops / (gflops * 1e9),
    }
    result.update(eval_throughput())
    if peer is None:
        peer = Path(__file__).resolve().parents[3] / "shared" / "bench" / "peer_torch_poil.py"
    result.update(peer_throughput(peer) if peer.exists() else {"peer_steps_per_s": None})
    result["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return result


def main(as_json: bool = False, peer: str | None = None) -> None:
    result = run_bench(Path(peer) if peer else None)
    if as_json:
        print(json.dumps(result))
        return
    for k, v in result.items():
        print(f"{k}: {v}")
