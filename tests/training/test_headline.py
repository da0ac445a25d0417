"""The headline numbers against their definitions, on runs long enough to tell windows apart:
"last k" is the mean over the last ten evaluations (not nine, not eleven; every one of a run
with fewer), and the evaluation
schedule is the one its docstring and the paper's protocol state, at every scale."""

from __future__ import annotations

import numpy as np
import pytest

from poil.envs.tasks import get_task
from poil.evaluate.rollout import evaluation_steps
from poil.reproduce.model import SCALES
from poil.training.config import Member
from poil.training.run import TrainConfig
from poil.training.summary import summarize


def test_last_k_is_the_mean_of_exactly_the_last_ten_of_fifteen_evaluations():
    steps = [1000 * (i + 1) for i in range(15)]
    # Each step's episodes average to a distinct power of two, so any other window sums to
    # another number.
    per_step = {s: float(2**i) for i, s in enumerate(steps)}
    rows = [
        {"member": 0, "step": s, "episode": e, "return": per_step[s] + d}
        for s in steps
        for e, d in enumerate((-1.0, 1.0))
    ]
    cfg = TrainConfig(algo="bc", task="hopper", dataset="unused.npz", steps=15_000)
    summary = summarize(cfg, get_task("hopper"), [Member(0)], rows)
    (member,) = summary["members"]
    assert member["last_k"] == 10 and member["last_k_steps"] == steps[-10:]
    assert member["last_k_return"] == sum(2.0**i for i in range(5, 15)) / 10
    assert member["last_k_score"] == pytest.approx(
        100 * (member["last_k_return"] + 20.272305) / (3234.3 + 20.272305)
    )
    assert member["final_return"] == 2.0**14 and member["best_step"] == 15_000
    assert summary["groups"][0]["last_k"] == 10
    assert "mean over the last 10 evaluations" in summary["headline"]


def test_a_run_of_five_evaluations_says_its_headline_averages_five():
    """A 5000-step run evaluated every 1000 steps: its headline is the mean of those 5, and
    every name and text says 5, not 10."""
    from poil.cli.train import format_summary

    steps = [1000 * (i + 1) for i in range(5)]
    rows = [
        {"member": m, "step": s, "episode": 0, "return": float(s + m)}
        for s in steps
        for m in (0, 1)
    ]
    cfg = TrainConfig(algo="bc", task="hopper", dataset="unused.npz", steps=5000, seeds=2)
    summary = summarize(cfg, get_task("hopper"), [Member(0), Member(1)], rows)
    for m, member in enumerate(summary["members"]):
        assert member["last_k"] == 5 and member["last_k_steps"] == steps
        assert member["last_k_return"] == np.mean(steps) + m
    (group,) = summary["groups"]
    assert group["last_k"] == 5
    assert group["last_k_return"] == {"mean": 3000.5, "std": 0.5}  # ddof=0: not 0.707
    assert "mean over the last 5 evaluations" in summary["headline"]
    assert "ddof=0" in summary["std"]
    assert not any("last10" in key for m in summary["members"] for key in m)
    table = format_summary({**summary, "reference_scores": {"source": None}, "env_id": "x"})
    assert "| last-5 return | last-5 score |" in table
    assert "3000.5 ± 0.5" in table and "ddof=0" in table and "last 5 evaluations" in table


def test_the_docstrings_schedule_for_100k_steps():
    """evaluation_steps' docstring: 10k, 20k, ..., 90k and 91k, 92k, ..., 100k."""
    want = [10_000 * k for k in range(1, 10)] + [90_000 + 1000 * k for k in range(1, 11)]
    assert evaluation_steps(100_000, 10_000, 1_000, 10_000) == want


@pytest.mark.parametrize(
    ("scale", "want"),
    [
        # full (the paper's 100k steps): every 10k, then every 1k over the last 10k.
        ("full", [10_000 * k for k in range(1, 10)] + [90_000 + 1000 * k for k in range(1, 11)]),
        # reduced, 20k steps: every 5k, then every 1k over the last 5k.
        ("reduced", [5_000, 10_000, 15_000, 16_000, 17_000, 18_000, 19_000, 20_000]),
        # smoke, 200 steps: every 100.
        ("smoke", [100, 200]),
    ],
)
def test_each_scales_schedule_and_its_last_ten(scale, want):
    sc = SCALES[scale]
    got = evaluation_steps(sc.steps, sc.eval_every, sc.eval_dense_every, sc.eval_dense_window)
    assert got == want
    # The headline window of the full scale is its dense stretch, exactly: 91k ... 100k.
    if scale == "full":
        assert got[-10:] == [90_000 + 1000 * k for k in range(1, 11)]


def test_the_last_step_is_always_evaluated_and_nothing_past_it():
    assert evaluation_steps(12_345, 10_000, 1_000, 10_000)[-1] == 12_345
    assert evaluation_steps(500, 10_000, 0, 0) == [500]
    assert max(evaluation_steps(7_000, 3_000, 1_000, 2_000)) == 7_000
    assert np.all(np.diff(evaluation_steps(100_000)) > 0)
