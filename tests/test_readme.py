"""The README's Python example runs as written (on a run this test trains)."""

from __future__ import annotations

import re
from pathlib import Path

from pendulum import controller_demonstrations, tiny_config
from poil.data.loaders import save_npz
from poil.train.run import train

README = Path(__file__).resolve().parents[1] / "README.md"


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
