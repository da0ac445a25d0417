"""The analysis scripts under scripts/ run on a real run directory and report what they say."""

import json
import os
import re
import shlex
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


def _queue_calls() -> list[tuple[str, str, tuple[str, ...]]]:
    """(experiment, scale, methods) of each `poil reproduce` in reproduce_paper.sh's queue."""
    text = (SCRIPTS / "reproduce_paper.sh").read_text()
    queue = text[text.index("queue() {") : text.index("\n}\n", text.index("queue() {"))]
    variables = dict(re.findall(r'local (\w+)="([^"]*)"', queue))
    calls = []
    for line in re.sub(r"\\\n\s*", " ", queue).splitlines():
        if '"${poil[@]}" reproduce' not in line:
            continue
        line = line.split("#")[0].replace('"${common[@]}"', "").replace('"${poil[@]}"', "")
        for name, value in variables.items():
            line = line.replace(f"${name}", value)
        words = shlex.split(line)
        assert words[0] == "reproduce", line
        methods = tuple(words[words.index("--methods") + 1 :]) if "--methods" in words else ()
        calls.append((words[1], words[words.index("--scale") + 1], methods))
    return calls


def test_the_paper_queue_names_known_experiments_scales_and_methods():
    """A name the queue gets wrong stops every lane (the script runs under set -e)."""
    from poil.reproduce.experiments import SCALES, get_experiment, groups
    from poil.reproduce.runner import select

    calls = _queue_calls()
    assert len(calls) >= 8 and {c[0] for c in calls} >= {"table1", "table2", "table3", "table4"}
    for experiment, scale, methods in calls:
        assert scale in SCALES
        exp = get_experiment(experiment)
        assert select(groups(exp.cells), exp.name, (), methods)  # raises on an unknown method


def test_the_paper_queue_reports_where_each_experiment_stands(tmp_path):
    """--status: one `poil status` line per experiment and scale of the queue, nothing run."""
    work = tmp_path / "work"
    out = subprocess.run(
        [str(SCRIPTS / "reproduce_paper.sh"), "--status"],
        env={**os.environ, "WORK": str(work)},
        capture_output=True,
        text=True,
        check=True,
    ).stdout.splitlines()
    expected = list(dict.fromkeys((e, s) for e, s, _ in _queue_calls()))
    assert [tuple(line.split(":")[0].split(" at scale ")) for line in out] == expected
    assert all(" groups done " in line for line in out) and not work.exists()
