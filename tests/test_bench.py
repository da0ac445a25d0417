"""The benchmark's measurements are sane (no timing targets here: those live in `poil bench`)."""

import pytest

from poil.bench import BATCH, OBS, step_flops, train_throughput


def test_step_flops_covers_forward_and_backward_matmuls():
    forward = 2 * BATCH * (OBS * 256 + 256 * 256 + 256 * 12)
    flops = step_flops()
    # backward costs at least as much as forward again; elementwise work adds a little more
    assert 2 * forward <= flops <= 6 * forward


def test_train_throughput_reports_positive_rates():
    out = train_throughput(2, chunk=5, repeats=1, obs=3, act=2, batch=8)
    assert out["members"] == 2
    assert out["member_steps_per_s"] > 0 and out["compile_s"] >= 0
    assert out["member_steps_per_s"] == out["steps_per_s_per_member"] * 2


def test_step_flops_of_a_value_based_algorithm_counts_its_critics():
    # O-DICE trains twin value nets besides the policy: several times BC's matmul work
    shape = {"obs": 3, "act": 2, "batch": 8}
    assert step_flops(algo="odice", **shape) > 3 * step_flops(algo="bc", **shape)
    out = train_throughput(1, chunk=3, repeats=1, algo="iq_learn", **shape)
    assert out["member_steps_per_s"] > 0


def test_collection_is_timed_against_bare_stepping_in_alternating_pairs():
    from poil.bench import collect_throughput

    out = collect_throughput(None, workers=2, repeats=3, episodes=2)
    assert out["collect_task"] == "hopper" and out["collect_steps"] > 0
    each = out["collect_vs_bare_each"]
    assert len(each) == 3 and each == sorted(each) and out["collect_vs_bare"] == each[1]
    assert out["collect_steps_per_s"] > 0 and out["collect_bare_env_steps_per_s"] > 0
    assert out["collect_steps_per_s"] / out["collect_bare_env_steps_per_s"] == (
        pytest.approx(out["collect_vs_bare"])
    )
