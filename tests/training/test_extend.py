"""A run extended to more steps (``resume=True`` with a larger ``steps``) ends as a run made that
long at once; a shorter one is refused."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from poil.training.run import RunExistsError, train
from tests.pendulum import tiny_config


def test_a_finished_run_extended_equals_a_run_that_long_at_once(two_demos_path, tmp_path, capsys):
    short = tiny_config(two_demos_path, steps=40)  # evaluated at 20, 40
    long = replace(short, steps=80)  # at 20, 40, 60, 80: the short run's steps among them
    once = train(long, tmp_path / "once", progress=False)
    train(short, tmp_path / "ext", progress=False)
    with pytest.raises(RunExistsError, match="pass --resume to extend it to 80 steps"):
        train(long, tmp_path / "ext", progress=False)
    with pytest.raises(RunExistsError, match="--steps 20 would shorten it"):
        train(replace(short, steps=20), tmp_path / "ext", progress=False, resume=True)
    capsys.readouterr()
    extended = train(long, tmp_path / "ext", progress=False, resume=True)
    assert "note" not in capsys.readouterr().err  # every evaluation of the schedule is there
    assert extended == once
    for name in ("eval.csv", "metrics.jsonl"):
        assert (tmp_path / "ext" / name).read_text() == (tmp_path / "once" / name).read_text()
    for name in ("checkpoint.npz", "policies.npz"):  # the whole state; the final policies
        a, b = np.load(tmp_path / "once" / name), np.load(tmp_path / "ext" / name)
        assert a.files == b.files
        for k in a.files:
            np.testing.assert_array_equal(a[k], b[k])
    record = json.loads((tmp_path / "ext" / "config.json").read_text())
    assert record["config"] == json.loads((tmp_path / "once" / "config.json").read_text())["config"]
    assert record["config"]["steps"] == 80 and record["extended_from_steps"] == [40]
    assert train(long, tmp_path / "ext", progress=False) == once  # finished: read, not trained


def test_evaluations_a_moved_dense_window_asks_for_are_named(two_demos_path, tmp_path, capsys):
    """Evaluated every 20 steps over the last 60: 50 steps are evaluated at 20, 40, 50; 70 at 30,
    50, 70, so step 30, which the short run went past, is named, and the run goes on."""
    short = tiny_config(
        two_demos_path, steps=50, chunk=10, eval_every=0, eval_dense_every=20, eval_dense_window=60
    )
    train(short, tmp_path / "run", progress=False)
    capsys.readouterr()
    summary = train(replace(short, steps=70), tmp_path / "run", progress=False, resume=True)
    (note,) = [x for x in capsys.readouterr().err.splitlines() if "note" in x]
    assert "step(s) 30," in note and "goes on from step 50" in note
    assert summary["members"][0]["last_k_steps"] == [20, 40, 50, 70]
