"""Start-up: the command line answers without JAX, and the persistent compilation cache."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import jax

from poil import compile_cache


def test_the_command_line_parses_without_importing_jax():
    code = (
        "import sys, poil.cli\n"
        "try:\n    poil.cli.main(['train', 'poil', '--help'])\nexcept SystemExit:\n    pass\n"
        "print('jax' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "--bc-weight" in out.stdout and out.stdout.strip().endswith("False")


def test_the_compile_cache_directory(monkeypatch, tmp_path):
    monkeypatch.delenv(compile_cache.ENV_VAR, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert compile_cache.cache_dir() == tmp_path / "xdg" / "poil" / "xla"
    monkeypatch.setenv(compile_cache.ENV_VAR, str(tmp_path / "mine"))
    assert compile_cache.cache_dir() == tmp_path / "mine"
    for off in ("off", "0", "OFF"):
        monkeypatch.setenv(compile_cache.ENV_VAR, off)
        assert compile_cache.cache_dir() is None


def test_a_cache_jax_was_given_is_kept(monkeypatch, tmp_path):
    given = jax.config.jax_compilation_cache_dir  # the tests' own (conftest)
    assert given
    monkeypatch.setenv(compile_cache.ENV_VAR, str(tmp_path / "other"))
    assert compile_cache.enable_compile_cache() == Path(given)
    assert jax.config.jax_compilation_cache_dir == given


def test_a_second_identical_run_compiles_from_the_cache(demo_path, tmp_path):
    """Two processes train the same tiny run with one fresh cache: the first writes its
    programs there, the second finds every one of them (it writes nothing new) and says on
    screen that it is compiling, and where the cache is."""
    import os

    from tests.pendulum import train_args

    cache = tmp_path / "cache"
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}  # not the tests'
    env[compile_cache.ENV_VAR] = str(cache)
    entries = []
    for run in ("one", "two"):
        args = train_args(demo_path, tmp_path / run)
        args[args.index("--no-progress")] = "--progress"
        out = subprocess.run(
            [sys.executable, "-m", "poil.cli", *args],
            capture_output=True,
            text=True,
            env=env,
            check=True,
        )
        assert f"compiling the training program for 4 member(s) (cached in {cache}" in out.stderr
        entries.append(sorted(p.name for p in cache.iterdir()))
    assert any(name.startswith("jit_all_members") for name in entries[0])
    assert entries[1] == entries[0]
