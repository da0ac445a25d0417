"""The benchmark's measurements are sane (no timing targets here: those live in `poil bench`)."""

import json
import subprocess
import sys

import pytest

from poil.bench import BATCH, OBS, step_flops, train_throughput
from tests import ROOT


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


def test_collection_is_timed_against_bare_stepping_in_alternating_pairs(monkeypatch):
    import poil.bench as bench

    bare_times = iter([4.0, 2.0, 3.0])  # the bare side's seconds, pair by pair
    real_bare = bench._bare_steps
    monkeypatch.setattr(bench, "_bare_steps", lambda *a: (real_bare(*a), next(bare_times))[1])
    out = bench.collect_throughput(None, workers=2, repeats=3, episodes=2)
    assert out["collect_task"] == "hopper" and out["collect_steps"] > 0
    assert out["collect_repeats"] == 3
    each = out["collect_vs_bare_each"]
    assert len(each) == 3 and each == sorted(each) and out["collect_vs_bare_median"] == each[1]
    # Best against best: the bare side's best is its 2.0 s, whatever pair it came in.
    steps = out["collect_steps"]
    assert out["collect_bare_env_steps_per_s"] == pytest.approx(steps / 2.0)
    assert out["collect_steps_per_s"] / out["collect_bare_env_steps_per_s"] == (
        pytest.approx(out["collect_vs_bare"])
    )
    assert out["collect_steps_per_s"] > 0


def test_collect_overhead_script_measures_each_part():
    from poil.embedded import expert_path

    script = ROOT / "benchmarks" / "collect_overhead.py"
    args = [
        sys.executable,
        str(script),
        "--expert",
        str(expert_path("hopper")),
        "--task",
        "hopper",
        "--episodes",
        "2",
        "--repeats",
        "1",
    ]
    out = json.loads(subprocess.run(args, capture_output=True, text=True, check=True).stdout)
    assert out["task"] == "hopper" and out["steps"] > 0
    assert out["interleaved"]["1"] == 1.0 and set(out["interleaved"]) == {"1", "2", "4", "8"}
    assert out["writer_ms_per_episode"] > 0 and out["expert_us"]["8"] > 0


def test_json_records_the_device_it_trained_on(monkeypatch, capsys, tmp_path):
    import jax

    import poil.bench as bench

    # Every measurement stubbed out but the training's: the JSON's device fields are the point.
    monkeypatch.setattr(bench, "matmul_gflops", lambda: 1.0)
    monkeypatch.setattr(bench, "step_flops", lambda: 1e6)
    real_train = bench.train_throughput
    tiny = {"chunk": 3, "repeats": 1, "obs": 3, "act": 2, "batch": 8}
    monkeypatch.setattr(bench, "train_throughput", lambda m: real_train(m, **tiny))
    for name in ("eval_throughput", "startup_times"):
        monkeypatch.setattr(bench, name, dict)
    monkeypatch.setattr(bench, "collect_throughput", lambda experts: {})
    bench.main(as_json=True, members=(1, 3))
    out = json.loads(capsys.readouterr().out)
    assert out["platform"] == jax.default_backend() == "cpu"
    assert out["device"] == jax.devices()[0].device_kind
    assert out["device_count"] == out["cpu_devices"] == jax.local_device_count() == 2
    assert [t["devices"] for t in out["train"]] == [1, 2]  # members split across both


def test_the_regression_check_flags_a_fall_of_more_than_15_percent():
    import importlib.util

    from tests import ROOT

    spec = importlib.util.spec_from_file_location("regression", ROOT / "benchmarks/regression.py")
    regression = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(regression)
    recorded = {"eval_vs_plain_loop": 5.0, "collect_vs_bare": 1.0, "help_s": 0.30}
    now = {"eval_vs_plain_loop": 4.0, "collect_vs_bare": 0.9, "roofline_fraction": 0.1}
    now["help_s"] = 0.36
    fell = regression.falls(now, recorded)
    # Evaluation 20% down and start-up 20% slower fail; collection 10% down does not; a figure
    # with no record is not judged.
    assert [line.split(" ")[0] for line in fell] == ["eval_vs_plain_loop", "help_s"]
    assert regression.falls({**now, "eval_vs_plain_loop": 4.5, "help_s": 0.3}, recorded) == []
