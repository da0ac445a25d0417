"""Training throughput of the fused loop: steps/s per member and aggregate, compile time apart.

    python benchmarks/train_throughput.py --algo poil --obs 11 --act 3 --members 1 3 27

Shapes default to Hopper (obs 11, act 3), batch 256, a 2x256 policy, 1000 expert transitions.
"""

from __future__ import annotations

import argparse
import json
import time

import jax.numpy as jnp
import numpy as np

from poil.algos import get_algorithm
from poil.algos.base import DataStats
from poil.nets.policy import PolicySpec
from poil.train.loop import Trainer


def measure(algo_name: str, obs: int, act: int, members: int, batch: int, steps: int) -> dict:
    algo = get_algorithm(algo_name)
    rng = np.random.default_rng(0)
    data = {
        "observations": rng.normal(size=(1000, obs)).astype(np.float32),
        "actions": rng.uniform(-1, 1, (1000, act)).astype(np.float32),
    }
    stats = DataStats(jnp.zeros(obs), jnp.ones(obs), -jnp.ones(act), jnp.ones(act))
    trainer = Trainer(
        algo,
        algo.make_config(PolicySpec(obs, act)),
        [algo.default_hparams()] * members,
        list(range(members)),
        data,
        stats,
        batch,
    )
    state = trainer.init()
    t0 = time.perf_counter()
    state, _ = trainer.run(state, steps)
    compile_and_first = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(2):
        state, _ = trainer.run(state, steps)
    dt = (time.perf_counter() - t0) / 2
    return {
        "algo": algo_name,
        "members": members,
        "batch": batch,
        "steps_per_s_per_member": steps / dt,
        "member_steps_per_s": steps * members / dt,
        "compile_s": compile_and_first - dt,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--algo", default="poil")
    p.add_argument("--obs", type=int, default=11)
    p.add_argument("--act", type=int, default=3)
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--members", type=int, nargs="+", default=[1, 3, 27])
    a = p.parse_args()
    for m in a.members:
        print(json.dumps(measure(a.algo, a.obs, a.act, m, a.batch, a.steps)))


if __name__ == "__main__":
    main()
