"""Same seed, same layout, same numbers: a store records the layout its groups trained with
(JAX CPU devices, XLA threads), `poil reproduce` trains in it whatever the machine's cores,
refuses to mix another into it, and `--check` reruns a stored group against the store; a
`poil train` run resumes in the layout it started in."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from poil.devices import ONE_CORE, CpuLayout, recorded_layout
from poil.reproduce.refresh import common_layout
from poil.training.run import RunExistsError, train
from poil.training.run_dir import RunDir
from poil.validation import ConfigError
from tests import TESTS
from tests.expert_files import hopper_experts
from tests.pendulum import tiny_config

TINY = [sys.executable, str(TESTS / "kill_target.py")]  # `poil reproduce tiny --scale smoke`


@pytest.fixture(scope="module")
def tiny_store(tmp_path_factory):
    """The tiny experiment reproduced once by the command line, on a machine that would give
    it two CPU devices (POIL_CPU_DEVICES=2): its store and the arguments that made it."""
    base = tmp_path_factory.mktemp("layout")
    args = [
        "--experts",
        str(hopper_experts(base)),
        "--work",
        str(base / "work"),
        "--results",
        str(base / "results"),
        "--data-root",
        str(base / "minari"),
    ]
    env = {**os.environ, "POIL_CPU_DEVICES": "2"}
    subprocess.run([*TINY, *args], check=True, capture_output=True, env=env, cwd=TESTS)
    return base / "results" / "tiny" / "smoke", args, env


def test_the_store_records_one_device_and_one_thread_whatever_the_cores(tiny_store):
    store, _, _ = tiny_store
    prov = json.loads((store / "provenance.json").read_text())
    assert prov["layout"] == {"cpu_devices": 1, "xla_threads": 1}
    assert {json.dumps(e["layout"]) for e in prov["groups"].values()} == {
        json.dumps(ONE_CORE.to_json())
    }
    assert "each group on 1 JAX CPU device, 1 XLA thread" in (store / "table.md").read_text()


def test_check_reruns_a_stored_group_to_the_stores_rows(tiny_store):
    store, args, env = tiny_store
    prov = json.loads((store / "provenance.json").read_text())
    gid = Path(next(iter(prov["groups"].values()))["run_dir"]).name
    done = subprocess.run(
        [*TINY, *args, "--check", gid], capture_output=True, text=True, env=env, cwd=TESTS
    )
    assert done.returncode == 0, done.stderr[-2000:]
    line = next(x for x in done.stdout.splitlines() if "rows equal the store's" in x)
    n = int(line.split(" of ")[1].split()[0])
    assert n > 0 and f": {n} of {n} rows equal" in line
    assert "  versions as stored" in done.stdout  # same environment as the store's
    # One stored number changed: the check names that row and fails.
    csv_path = store / "results.csv"
    text = csv_path.read_text()
    rows = list(csv.DictReader(text.splitlines()))
    target = next(r for r in rows if r["metric"] == "last10_return")
    changed = text.replace(target["value"], str(float(target["value"]) + 1.0), 1)
    try:
        csv_path.write_text(changed)
        bad = subprocess.run(
            [*TINY, *args, "--check", gid], capture_output=True, text=True, env=env, cwd=TESTS
        )
    finally:
        csv_path.write_text(text)
    assert bad.returncode == 1
    assert f"{n - 1} of {n} rows equal" in bad.stdout and "last10_return: store" in bad.stdout
    # By how much: the one changed row, 1.0 off; the other metrics agree, so say nothing.
    (summary,) = [x for x in bad.stdout.splitlines() if "rows differ" in x]
    assert summary.strip().startswith("last10_return: 1 of ") and "largest difference 1;" in summary


def test_another_layout_is_refused_in_the_same_store(tiny_store):
    store, args, env = tiny_store
    done = subprocess.run(
        [*TINY, *args, "--devices", "2"], capture_output=True, text=True, env=env, cwd=TESTS
    )
    assert done.returncode == 2
    assert f"{store / 'provenance.json'}: layout: its groups trained with 1 JAX CPU device" in (
        done.stderr
    )


def test_a_store_mixing_layouts_is_refused(tmp_path):
    entries = {"a": {"layout": ONE_CORE.to_json()}, "b": {"layout": CpuLayout(2, 2).to_json()}}
    with pytest.raises(ConfigError, match="groups: trained with 2 layouts"):
        common_layout(entries, tmp_path / "provenance.json")
    # Records made before the layout was recorded: one core meant one device, one thread.
    assert recorded_layout({"cpu_cores": 1}) == ONE_CORE
    assert recorded_layout({"cpu_cores": 2}) is None


def test_a_run_resumes_only_in_the_layout_it_started_in(demo_path, tmp_path):
    cfg = tiny_config(demo_path)
    out = tmp_path / "run"
    assert train(cfg, out, progress=False, stop_after=cfg.chunk) is None
    run = RunDir(out)
    record = run.record()
    assert record["layout"]["cpu_devices"] == 2  # this process's (tests/conftest.py)
    record["layout"] = ONE_CORE.to_json()  # as if started on a one-core machine
    run.config_path.write_text(json.dumps(record))
    with pytest.raises(RunExistsError, match="layout: the run started with 1 JAX CPU device"):
        train(cfg, out, resume=True, progress=False)
    from poil.cli.train import algorithm_args

    settings = {k: v for k, v in cfg.settings().items() if k != "algo"}
    given = {**settings, **cfg.params.given(), "out": str(out), "resume": True}
    resumed = algorithm_args(cfg.algo)(**given)
    assert resumed.process_layout() == ONE_CORE


def test_check_names_the_versions_that_moved_since_the_store(tmp_path):
    from poil.provenance import cpu_description, package_versions
    from poil.reproduce.runner import versions_against_store

    now = package_versions()
    prov = tmp_path / "provenance.json"
    prov.write_text(json.dumps({"versions": {**now, "jax": "0.0.1"}, "groups": {}}))
    assert (
        versions_against_store(prov, "abc")
        == f"versions stored -> rerun: jax 0.0.1 -> {now['jax']}"
    )
    # A group's own record, where it has one, over the store's.
    entry = {"run_dir": "<work>/reduced/abc", "versions": {**now, "numpy": "1.0"}}
    prov.write_text(json.dumps({"versions": now, "groups": {"k": entry}}))
    assert (
        versions_against_store(prov, "abc")
        == f"versions stored -> rerun: numpy 1.0 -> {now['numpy']}"
    )
    # The processor's vector width, where the store recorded it.
    here = cpu_description()["vector_isa"]
    prov.write_text(json.dumps({"versions": now, "cpu": {"vector_isa": "sse2"}, "groups": {}}))
    assert (
        versions_against_store(prov, "abc")
        == f"versions stored -> rerun: vector ISA sse2 -> {here}"
    )
    # The code's content, where the group recorded it.
    from poil.provenance import code_digest

    entry = {"run_dir": "<work>/reduced/abc", "poil_code": "f" * 64}
    prov.write_text(json.dumps({"versions": now, "groups": {"k": entry}}))
    assert versions_against_store(prov, "abc") == (
        f"versions stored -> rerun: poil code {'f' * 16} -> {code_digest()[:16]}"
    )
