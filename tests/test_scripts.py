"""The analysis scripts under scripts/ run on a real run directory and report what they say."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from pendulum import controller_demonstrations, tiny_config
from poil.data.loaders import save_npz
from poil.train.run import train

SCRIPTS = Path(__file__).parents[1] / "scripts"


def test_action_saturation_reports_each_member_against_the_expert(tmp_path):
    demo = controller_demonstrations(episodes=2)
    save_npz(demo, tmp_path / "demo.npz")
    cfg = tiny_config(
        str(tmp_path / "demo.npz"),
        algo="bc",
        steps=600,
        hidden=(32, 32),
        batch_size=64,
        chunk=300,
        eval_every=600,
        eval_episodes=1,
        head="tanh",
    )
    train(cfg, tmp_path / "run", progress=False)
    out = subprocess.run(
        [sys.executable, str(SCRIPTS / "action_saturation.py"), str(tmp_path / "run")],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.splitlines()
    rows = [json.loads(line) for line in out if line.startswith("{")]
    assert [r["seed"] for r in rows] == [0, 1]
    # The expert's side, computed here from the first episode (actions in [-3, 3]).
    first = demo.actions[: demo.episode_starts[1]] / 3.0
    for r in rows:
        assert r["head"] == "tanh" and r["algo"] == "bc"
        assert r["expert_at_bound"] == round(float(np.mean(np.abs(first) >= 0.999)), 3)
        assert r["expert_mean_abs"] == round(float(np.mean(np.abs(first))), 3)
        assert 0.0 <= r["policy_at_bound"] <= 1.0
        # BC has learnt something: closer to the expert than always acting 0 would be.
        assert r["mse_to_expert"] < 0.5 * float(np.mean(first**2)), r
