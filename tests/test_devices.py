"""The CPU device count: set once before JAX starts (conftest asks for 2)."""

import json
import os
import subprocess
import sys
import warnings

import jax
import pytest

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
