"""Does a trained policy fail from the evaluation's reset states only, or everywhere?

Rolls each member of a finished run out (deterministic actions, 1000 steps) from the
environment's reset and from states of the demonstration it learned from (the simulator set to
the demonstration's state at step t), and prints the returns:

    python analysis/start_states.py RUN_DIR [--steps 0 5 20 100 500] [--members 0 1 2]

For the MuJoCo locomotion tasks, whose observation is qpos without the x position, then qvel.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from poil.policy.run_eval import load_run


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("run_dir", type=Path)
    p.add_argument("--steps", type=int, nargs="+", default=[0, 5, 20, 100, 500])
    p.add_argument("--members", type=int, nargs="+", default=None)
    p.add_argument("--horizon", type=int, default=1000)
    p.add_argument("--seed", type=int, default=10000, help="the reset's seed")
    a = p.parse_args()
    _, task, data, trainer, members, _, state, _ = load_run(a.run_dir)
    params = trainer.policy_params(state)
    act = jax.jit(trainer.act_fn())
    demo = np.asarray(data.observations)  # the selected demonstration(s), in order
    env = task.make_env()
    sim = env.unwrapped
    nq = sim.model.nq
    for m in a.members if a.members is not None else range(len(members)):
        one = jax.tree.map(lambda x, m=m: jnp.asarray(x[m]), params)
        returns = {}
        for start in ["reset", *a.steps]:
            obs, _ = env.reset(seed=a.seed)
            if start != "reset":
                o = demo[start].astype(np.float64)
                sim.set_state(np.concatenate([[0.0], o[: nq - 1]]), o[nq - 1 :])
                obs = o
            total = 0.0
            for _ in range(a.horizon):
                action = act(one, jnp.asarray(obs, jnp.float32), jax.random.PRNGKey(0))
                obs, reward, terminated, truncated, _ = env.step(np.asarray(action))
                total += float(reward)
                if terminated or truncated:
                    break
            returns[start] = round(total, 1)
        print(
            json.dumps(
                {"member": m, **members[m].hparams, "seed": members[m].seed, "returns": returns}
            )
        )


if __name__ == "__main__":
    main()
