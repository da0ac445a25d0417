"""A persistent XLA compilation cache, so that a second identical run skips compilation.

The command line turns it on for every command that compiles (``poil train``, ``eval``,
``reproduce``), and so does :func:`poil.training.run.train` for library users; others call
:func:`enable_compile_cache` themselves. Where it lives:
``$POIL_COMPILE_CACHE`` if set (``off`` turns it off), else ``$XDG_CACHE_HOME/poil/xla``, else
``~/.cache/poil/xla``. A cache that JAX was already given (``JAX_COMPILATION_CACHE_DIR``, as the
tests set) is left as it is. A cached program is the program XLA compiled: same numbers.
"""

from __future__ import annotations

import os
from pathlib import Path

ENV_VAR = "POIL_COMPILE_CACHE"
OFF = ("off", "0", "false", "no", "")
MIN_COMPILE_SECONDS = 0.0
"""Every program is kept (the small ones too: an evaluation policy, an initialiser)."""


def default_cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "poil" / "xla"


def cache_dir() -> Path | None:
    """Where the cache is (None: turned off by ``$POIL_COMPILE_CACHE``)."""
    value = os.environ.get(ENV_VAR)
    if value is None:
        return default_cache_dir()
    return None if value.strip().lower() in OFF else Path(value).expanduser()


def enable_compile_cache() -> Path | None:
    """Point JAX's persistent compilation cache at :func:`cache_dir`; returns the directory in
    use, or None when the cache is off. The programs compiled after the call go there (JAX
    builds its cache at the first compilation that has a directory)."""
    import jax

    given = jax.config.jax_compilation_cache_dir
    if given:
        return Path(given)
    path = cache_dir()
    if path is None:
        return None
    path.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_SECONDS)
    return path
