"""How many CPU devices JAX exposes, so that members can train on every core at once.

XLA's CPU backend runs one program on about 1.3 of this machine's 2 cores (benchmarks/RESULTS.md);
as two CPU devices, each running half of the members, the same program uses both. The count has
to be set before JAX creates its backend, so ``poil``'s command line calls :func:`configure_cpu`
first thing; library users call it themselves before touching any JAX array.

``POIL_CPU_DEVICES=N`` overrides the default (the cores this process may run on); ``1`` turns
the split off.
"""

from __future__ import annotations

import os
import warnings

ENV_VAR = "POIL_CPU_DEVICES"


def available_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def configure_cpu(count: int | None = None) -> int:
    """Expose ``count`` CPU devices (default: $POIL_CPU_DEVICES, else the available cores).

    Returns the count asked for. Too late (JAX's backend already exists) is a warning, not an
    error: training still runs, on the devices that exist.
    """
    import jax

    if count is None:
        count = int(os.environ.get(ENV_VAR, available_cores()))
    if count < 1:
        raise ValueError(f"{ENV_VAR} must be at least 1, got {count}")
    try:
        jax.config.update("jax_num_cpu_devices", count)
    except RuntimeError as e:  # the backend is initialised already
        if jax.default_backend() == "cpu" and jax.local_device_count() != count:
            warnings.warn(f"poil: cannot set the CPU device count to {count} ({e})", stacklevel=2)
    return count
