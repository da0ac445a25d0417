"""A library run (``poil.training.run.train``, no command line) keeps its programs in the
persistent compilation cache, as ``poil train`` does, and says why when it has none."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from poil import compile_cache
from poil.training.run import _compiling_line

ROOT = Path(__file__).resolve().parents[2]
LIBRARY_RUN = """
import sys
import jax.numpy as jnp
jnp.arange(3.0).sum().block_until_ready()  # a program compiled before the run, with no cache
from poil.training.run import train
from tests.pendulum import tiny_config
train(tiny_config(sys.argv[1], steps=20, seeds=1), sys.argv[2], progress=True)
"""


def test_a_library_run_compiles_into_the_persistent_cache(demo_path, tmp_path):
    cache = tmp_path / "cache"
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}  # not the tests'
    env[compile_cache.ENV_VAR] = str(cache)
    out = subprocess.run(
        [sys.executable, "-c", LIBRARY_RUN, demo_path, str(tmp_path / "run")],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
        check=True,
    )
    assert f"(cached in {cache}: an identical run compiles from it)" in out.stderr
    assert any(p.name.startswith("jit_all_members") for p in cache.iterdir())


def test_the_compiling_line_says_why_there_is_no_cache(monkeypatch):
    assert "(cached in /c: an identical run" in _compiling_line(2, "/c")
    for off in ("off", "0"):
        monkeypatch.setenv(compile_cache.ENV_VAR, off)
        line = _compiling_line(2, None)
        assert line.endswith(f"(no compilation cache: {compile_cache.ENV_VAR}={off} turns it off)")
    monkeypatch.setenv(compile_cache.ENV_VAR, "/somewhere")  # set, yet JAX was given none
    assert _compiling_line(2, None).endswith("member(s) (no compilation cache)")
