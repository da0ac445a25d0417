"""POIL's collapse (the log-std at its clamp, every preference won) is named once, on stderr and
in the summary."""

from __future__ import annotations

import numpy as np

from poil.training.run import train
from poil.training.summary import collapse_warning, collapsed_members
from tests.pendulum import tiny_config


def row(step, member, log_std, accuracy=None, **more):
    out = {"step": step, "member": member, "loss": 0.1, "log_std": log_std, **more}
    if accuracy is not None:
        out["preference_accuracy"] = accuracy
    return out


def test_the_collapse_is_a_log_std_at_its_clamp_with_every_preference_won():
    rows = [
        row(1000, 0, 1.80, 1.0),  # not yet at the clamp
        row(1000, 1, 1.97, 0.99),  # at the clamp, a preference lost
        row(1000, 2, 1.96, 1.0),  # within 0.05 of 2.0: collapsed
        row(1000, 3, 1.99),  # BC: no preference accuracy, never POIL's collapse
        row(2000, 0, 1.99, 1.0),
        row(2000, 1, 1.97, 1.0),
        row(2000, 2, 1.99, 1.0),
    ]
    found = collapsed_members(rows, 2.0)
    assert {m: r["step"] for m, r in found.items()} == {0: 2000, 1: 2000, 2: 1000}
    assert collapsed_members(rows, 2.0, steps={1000}) == {2: rows[2]}
    assert collapsed_members(rows, 3.0) == {}  # another clamp: far from it
    assert collapsed_members(rows[:4], 2.0, steps={2000}) == {}
    line = collapse_warning({2: rows[2]}, 2.0)
    assert line.startswith("member 2: log-std at its clamp (1.96 of 2.0) with preference accuracy")
    assert "--bc-weight 1" in line and "--head tanh" in line
    assert "at step 2000 (also member(s) 1, 2)" in collapse_warning(found, 2.0)


def test_a_run_that_collapses_says_so_once_and_records_it(demo_path, tmp_path, monkeypatch, capsys):
    """Member 0's chunk means fabricated into the collapse (a real one takes longer than a test
    should run); member 1 trains as it does."""
    import poil.training.run as run_module

    cfg = tiny_config(demo_path, steps=60, eval_every=20)
    real = run_module._run_chunk

    def collapsing(*args):
        state, metrics, dt = real(*args)
        metrics = {k: np.array(v) for k, v in metrics.items()}
        metrics["log_std"][0] = cfg.log_std_max - 0.01
        metrics["preference_accuracy"][0] = 1.0
        return state, metrics, dt

    monkeypatch.setattr(run_module, "_run_chunk", collapsing)
    summary = train(cfg, tmp_path / "run", progress=False)
    printed = [x for x in capsys.readouterr().err.splitlines() if "collapse" in x]
    assert len(printed) == 1  # at the first evaluation, not again at the two after it
    assert printed[0].startswith("poil: warning: member 0: log-std at its clamp (1.99 of 2.0)")
    assert "at step 20" in printed[0] and "also member" not in printed[0]
    assert summary["warnings"] == [printed[0].removeprefix("poil: warning: ")]

    monkeypatch.setattr(run_module, "_run_chunk", real)
    plain = train(cfg, tmp_path / "plain", progress=False)
    assert plain["warnings"] == [] and "collapse" not in capsys.readouterr().err
