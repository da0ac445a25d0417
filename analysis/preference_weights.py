"""Which demonstrations does POIL's preference loss learn from, on a tanh head?

POIL's loss -log sigma(beta m), with the margin m = log pi(a_E|s) - log pi(a|s), gives each
pair the gradient of its log-probabilities times beta * sigma(-beta m): a pair whose margin is
already large teaches little. Under the tanh head log pi(a_E|s) carries the constant
-sum log(1 - a_E^2), about 13 nats per expert component clamped at 1 - 1e-6 and 6 at 1 - 1e-3,
so how much each state teaches depends on how many of its expert components sit at the bound.
For each member of a finished run, on the demonstration's own states, with negatives drawn
as the run's POIL draws them (``poil.algos.poil.log_probs``; ``--samples`` per state, a fixed
key): the mean margin and the mean
weight sigma(-beta m) of the states grouped by their number of expert components at the bound,
and each group's share of the states and of the summed weight. No simulation.

    python analysis/preference_weights.py RUN_DIR [RUN_DIR ...] [--samples 16]

One JSON line per member and group.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from poil.algos.poil import log_probs
from poil.nets.policy import normalize_action
from poil.policy.run_eval import load_run


def margins(config, params, batch: dict, key: jax.Array, samples: int) -> np.ndarray:
    """log pi(a_E|s) - log pi(a|s) for ``samples`` negatives per state, drawn as the run's POIL
    draws them: (samples, states)."""

    def one(k: jax.Array) -> jnp.ndarray:
        logp_expert, logp_agent, _ = log_probs(config, params, batch, k)
        return logp_expert - logp_agent

    return np.asarray(jax.vmap(one)(jax.random.split(key, samples)))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("run_dirs", type=Path, nargs="+")
    p.add_argument("--samples", type=int, default=16)
    p.add_argument("--bound", type=float, default=0.999)
    a = p.parse_args()
    for run_dir in a.run_dirs:
        cfg, _, data, trainer, members, _, state, _ = load_run(run_dir)
        if cfg.algo != "poil":
            raise SystemExit(f"{run_dir}: a POIL run is needed, got algo {cfg.algo!r}")
        params = trainer.policy_params(state)
        obs = jnp.asarray(np.asarray(data.observations), jnp.float32)
        actions = jnp.asarray(np.asarray(data.actions), jnp.float32)
        first = jax.tree.map(lambda x: jnp.asarray(x[0]), params)  # the bounds are every member's
        scaled = np.asarray(normalize_action(first, actions))
        at_bound = np.sum(np.abs(scaled) >= a.bound, axis=-1)
        for m, member in enumerate(members):
            one = jax.tree.map(lambda x, m=m: jnp.asarray(x[m]), params)
            beta = float(member.hparams["beta"])
            batch = {"observations": obs, "actions": actions}
            margin = margins(trainer.config, one, batch, jax.random.PRNGKey(0), a.samples)
            weight = np.mean(1.0 / (1.0 + np.exp(beta * margin)), axis=0)  # sigma(-beta m)
            total = float(np.sum(weight))
            for count in np.unique(at_bound):
                rows = at_bound == count
                print(
                    json.dumps(
                        {
                            "run": run_dir.name,
                            "head": cfg.head,
                            "tanh_eps": cfg.tanh_eps,
                            **member.hparams,
                            "seed": member.seed,
                            "at_bound": int(count),
                            "states": round(float(np.mean(rows)), 3),
                            "margin": round(float(np.mean(margin[:, rows])), 2),
                            "weight": round(float(np.mean(weight[rows])), 4),
                            "weight_share": round(float(np.sum(weight[rows])) / total, 3),
                        }
                    )
                )


if __name__ == "__main__":
    main()
