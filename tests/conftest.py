"""Shared fixtures. Tests build their own tiny data: nothing from ../shared, no downloads."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from pathlib import Path

import pytest

# The tests compile the same small programs many times over (a second trainer with the same
# seeds, a resumed run, a CLI subprocess): one XLA compilation cache for the whole session,
# inherited by subprocesses through the environment, compiles each of them once. It starts
# empty, so every session still compiles everything it runs at least once.
_XLA_CACHE = tempfile.mkdtemp(prefix="poil-tests-xla-cache-")
atexit.register(shutil.rmtree, _XLA_CACHE, ignore_errors=True)
os.environ.update(
    JAX_COMPILATION_CACHE_DIR=_XLA_CACHE,
    JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0",
    JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="-1",
)

import jax  # noqa: E402  (after the environment it reads)

from poil.devices import configure_cpu  # noqa: E402

jax.config.update("jax_compilation_cache_dir", _XLA_CACHE)  # in case jax was imported earlier
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)

# Two CPU devices whatever the machine, so every training test also runs the member split.
configure_cpu(2)


@pytest.fixture
def minari_root(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An empty local Minari root, set as $MINARI_DATASETS_PATH for the test."""
    root = tmp_path / "minari"
    root.mkdir()
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return root
