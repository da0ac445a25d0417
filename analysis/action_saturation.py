"""Where do a trained policy's actions sit on the states it learned from?

For each member of a finished run: its deterministic actions on the demonstration's own states,
the fraction of action components at the bound (|a| >= 0.999 of the action range) and their
mean magnitude, the same for the expert's actions, and the mean squared error to the expert's
actions (all in the action range scaled to [-1, 1]). No simulation: the states are the
dataset's.

    python analysis/action_saturation.py RUN_DIR [RUN_DIR ...]

One JSON line per member.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from poil.nets.policy import normalize_action
from poil.policy.run_eval import load_run_policies


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("run_dirs", type=Path, nargs="+")
    p.add_argument("--bound", type=float, default=0.999)
    a = p.parse_args()
    for run_dir in a.run_dirs:
        cfg, _, data, policies = load_run_policies(run_dir)
        obs = np.asarray(data.observations, np.float32)
        # every member has the run's action bounds: the expert's side is scaled once
        expert = np.asarray(normalize_action(policies[0].params, np.asarray(data.actions)))
        for policy in policies:
            ours = np.asarray(normalize_action(policy.params, policy.act(obs)))
            row = {
                "run": run_dir.name,
                "algo": cfg.algo,
                "head": cfg.head,
                **policy.member.get("hparams", {}),
                "seed": policy.member["seed"],
                "policy_at_bound": round(float(np.mean(np.abs(ours) >= a.bound)), 3),
                "expert_at_bound": round(float(np.mean(np.abs(expert) >= a.bound)), 3),
                "policy_mean_abs": round(float(np.mean(np.abs(ours))), 3),
                "expert_mean_abs": round(float(np.mean(np.abs(expert))), 3),
                "mse_to_expert": round(float(np.mean((ours - expert) ** 2)), 4),
            }
            print(json.dumps(row))


if __name__ == "__main__":
    main()
