"""The CPU device count: set once before JAX starts (conftest asks for 2), and only for JAX's
CPU backend."""

import json
import os
import subprocess
import sys
import warnings

import jax
import pytest

from poil import devices
from poil.devices import ENV_VAR, configure_cpu


def test_count_is_validated_and_late_changes_warn(monkeypatch):
    with pytest.raises(ValueError, match="at least 1"):
        configure_cpu(0)
    jax.numpy.zeros(1)  # the backend exists from here on
    assert jax.local_device_count() == 2
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert configure_cpu(2) == 2  # already so: nothing to say
    with pytest.warns(UserWarning, match="cannot set the CPU device count to 3"):
        configure_cpu(3)
    monkeypatch.setenv(ENV_VAR, "2")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert configure_cpu() == 2


CLAIM = """
import json, os, sys, time
from poil.devices import claim_cores
cores = claim_cores(1, sys.argv[1])
print(json.dumps([cores, sorted(os.sched_getaffinity(0)), os.environ.get("XLA_FLAGS")]), flush=True)
time.sleep(float(sys.argv[2]))
"""


def _claim(lock_dir, hold):
    return subprocess.Popen(
        [sys.executable, "-c", CLAIM, str(lock_dir), str(hold)], stdout=subprocess.PIPE, text=True
    )


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs two allowed cores")
def test_processes_claim_distinct_cores_and_release_them_at_exit(tmp_path):
    holders = [_claim(tmp_path, 20), _claim(tmp_path, 20)]
    first = [json.loads(p.stdout.readline()) for p in holders]
    claimed = [cores for cores, _, _ in first]
    late = subprocess.run(
        [sys.executable, "-c", CLAIM, str(tmp_path), "0"], capture_output=True, text=True
    )
    for p in holders:
        p.kill()
        p.wait()
    after = subprocess.run(
        [sys.executable, "-c", CLAIM, str(tmp_path), "0"], capture_output=True, text=True
    )
    allowed = sorted(os.sched_getaffinity(0))
    free_now = len(allowed) - 2
    for cores, affinity, flags in first:
        assert cores is not None and affinity == cores and "multi_thread_eigen=false" in flags
    assert claimed[0] != claimed[1]
    late_cores = json.loads(late.stdout)[0]
    assert (late_cores is None) == (free_now == 0)  # every core held: runs unpinned
    assert json.loads(after.stdout)[0] == [allowed[0]]  # locks die with their processes


def test_the_cpu_is_predicted_as_jax_chooses_its_backend():
    no_files = set().__contains__  # which device files exist
    nvidia = {"/dev/nvidiactl"}.__contains__  # a container's NVIDIA device file
    cuda = ["xla_cuda12"]
    # $JAX_PLATFORMS: its first platform is the default, whatever is installed
    assert devices.will_run_on_cpu("cpu", cuda, {}, nvidia)
    assert devices.will_run_on_cpu("cpu,cuda", cuda, {}, nvidia)
    assert not devices.will_run_on_cpu("cuda", [], {}, no_files)
    assert not devices.will_run_on_cpu("gpu,cpu", [], {}, no_files)
    # unset: a CUDA plugin takes over only where it finds a visible NVIDIA GPU
    assert not devices.will_run_on_cpu(None, cuda, {}, nvidia)
    assert not devices.will_run_on_cpu("", ["xla_cuda13"], {"CUDA_VISIBLE_DEVICES": "0"}, nvidia)
    assert devices.will_run_on_cpu(None, cuda, {}, no_files)  # the plugin, but no GPU
    assert devices.will_run_on_cpu(None, [], {}, nvidia)  # a GPU, but JAX's CPU wheel alone
    assert devices.will_run_on_cpu(None, cuda, {"CUDA_VISIBLE_DEVICES": ""}, nvidia)  # Ray
    assert devices.will_run_on_cpu(None, cuda, {"CUDA_VISIBLE_DEVICES": "-1"}, nvidia)
    assert not devices.will_run_on_cpu(None, ["xla_rocm7"], {}, {"/dev/kfd"}.__contains__)
    assert devices.will_run_on_cpu(None, ["xla_rocm7"], {}, nvidia)


def test_the_prediction_agrees_with_the_backend_this_process_runs():
    assert devices.backend_is_cpu() == (jax.default_backend() == "cpu")


def test_nothing_cpu_only_is_configured_where_jax_runs_on_an_accelerator(monkeypatch, tmp_path):
    """With the backend predicted elsewhere: no CPU device count, no pinning, no thread flag."""
    monkeypatch.setattr(devices, "backend_is_cpu", lambda: False)
    updates = []
    monkeypatch.setattr(jax.config, "update", lambda *a: updates.append(a))
    monkeypatch.setattr(os, "sched_setaffinity", lambda *a: pytest.fail("pinned"))
    monkeypatch.setenv("XLA_FLAGS", "")
    assert configure_cpu(3) is None and configure_cpu() is None
    assert updates == []
    assert devices.claim_cores(1, tmp_path) is None
    assert os.environ["XLA_FLAGS"] == "" and not list(tmp_path.iterdir())  # no core locked
    # the same calls on a CPU backend do set the count (the spy shows the guard is the reason)
    monkeypatch.setattr(devices, "backend_is_cpu", lambda: True)
    assert configure_cpu(3) == 3 and updates == [("jax_num_cpu_devices", 3)]
