"""The README's Python example runs as written, on runs the tests train (pendulum, door, hopper)."""

from __future__ import annotations

import re
import subprocess
import sys

from poil.data.loaders import save_npz
from poil.training.run import train
from tests import ROOT
from tests.pendulum import controller_demonstrations, tiny_config
from tests.random_demos import random_demonstrations

README = ROOT / "README.md"


def test_the_policy_example_runs(tmp_path, monkeypatch, capsys):
    text = README.read_text()
    block = re.search(r"<!-- README example.*?-->\n```python\n(.*?)```", text, re.S).group(1)
    assert 'poil.load_policy("runs/hopper-poil"' in block
    demo = tmp_path / "demo.npz"
    save_npz(controller_demonstrations(episodes=1), demo)
    monkeypatch.chdir(tmp_path)
    train(
        tiny_config(str(demo), steps=20, chunk=20, eval_every=20),
        "runs/hopper-poil",
        progress=False,
    )
    exec(compile(block, "README.md", "exec"), {})
    printed = capsys.readouterr().out
    assert printed.startswith(
        "Policy(poil on InvertedPendulum-v5, --hidden 16, member seed 0 (beta=0.2, bc_weight=0, "
    )


def test_the_policy_example_runs_on_door_and_hopper(tmp_path):
    """The block in a fresh interpreter (where nothing of poil's has registered the Adroit
    environments yet) on a door policy, then a Hopper one: `gym.make(policy.env_id)` finds
    AdroitHandDoor-v1 because `poil.load_policy` registered it."""
    text = README.read_text()
    block = re.search(r"<!-- README example.*?-->\n```python\n(.*?)```", text, re.S).group(1)
    places = []
    for task in ("door", "hopper"):
        place = tmp_path / task
        demo = place / "demo.npz"
        place.mkdir()
        save_npz(random_demonstrations(task, 64), demo)
        cfg = tiny_config(
            str(demo), task=task, steps=20, chunk=20, seeds=1, hidden=(8,), eval_episodes=1
        )
        train(cfg, place / "runs" / "hopper-poil", progress=False)
        places.append(str(place))
    code = (
        "import os, sys\n"
        f"block = {block!r}\n"
        f"for place in {places!r}:\n"
        "    os.chdir(place)\n"
        "    exec(compile(block, 'README.md', 'exec'), {})\n"
        "    print('robotics imported:', 'gymnasium_robotics' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0].startswith("Policy(poil on door, --hidden 8, member seed 0 (")
    assert lines[2].startswith("Policy(poil on hopper, --hidden 8, member seed 0 (")
    assert all(float(lines[i].rsplit(" ", 1)[1]) < 1e9 for i in (0, 2))  # the returns
    assert lines[1] == "robotics imported: True"
