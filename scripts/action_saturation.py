"""Where do a trained policy's actions sit on the states it learned from?

For each member of a finished run: its deterministic actions on the demonstration's own states,
the fraction of action components at the bound (|a| >= 0.999 of the action range) and their
mean magnitude, the same for the expert's actions, and the mean squared error to the expert's
actions (all in the action range scaled to [-1, 1]). No simulation: the states are the
dataset's.

    python scripts/action_saturation.py RUN_DIR [RUN_DIR ...]

One JSON line per member.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from poil.policy.run_eval import load_run


def scaled(actions: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Actions mapped from [low, high] to [-1, 1]."""
    return 2.0 * (actions - low) / (high - low) - 1.0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("run_dirs", type=Path, nargs="+")
    p.add_argument("--bound", type=float, default=0.999)
    a = p.parse_args()
    for run_dir in a.run_dirs:
        cfg, task, data, trainer, members, _, state, _ = load_run(run_dir)
        params = trainer.policy_params(state)
        act = jax.jit(jax.vmap(trainer.act_fn(), in_axes=(None, 0, None)))
        space = task.make_env().action_space
        low, high = np.asarray(space.low), np.asarray(space.high)
        obs = jnp.asarray(np.asarray(data.observations), jnp.float32)
        expert = scaled(np.asarray(data.actions), low, high)
        for m, member in enumerate(members):
            one = jax.tree.map(lambda x, m=m: jnp.asarray(x[m]), params)
            policy = scaled(np.asarray(act(one, obs, jax.random.PRNGKey(0))), low, high)
            row = {
                "run": run_dir.name,
                "algo": cfg.algo,
                "head": cfg.head,
                **member.hparams,
                "seed": member.seed,
                "policy_at_bound": round(float(np.mean(np.abs(policy) >= a.bound)), 3),
                "expert_at_bound": round(float(np.mean(np.abs(expert) >= a.bound)), 3),
                "policy_mean_abs": round(float(np.mean(np.abs(policy))), 3),
                "expert_mean_abs": round(float(np.mean(np.abs(expert))), 3),
                "mse_to_expert": round(float(np.mean((policy - expert) ** 2)), 4),
            }
            print(json.dumps(row))


if __name__ == "__main__":
    main()
