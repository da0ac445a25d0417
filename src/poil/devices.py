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
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # numpy is not imported at start-up
    import numpy as np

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


SINGLE_THREAD_FLAG = "--xla_cpu_multi_thread_eigen=false"

_claimed: list[int] = []  # the locks' files stay open (and locked) until the process exits
_lock_files: list = []


def claim_cores(count: int, lock_dir: str | Path | None = None) -> list[int] | None:
    """Pin this process to ``count`` cores no other poil process on the machine holds.

    For processes that share a machine, one group each (Ray workers): unpinned, two processes
    of XLA's multi-threaded CPU backend contend for the cores and both run far slower than two
    pinned one per core (measured: docs/reproducing.md, "The Ray executor").
    Cores are claimed with advisory locks ``poil-core-<i>.lock`` in ``lock_dir`` (default: the
    temporary directory), held until the process exits. Pinned to one core, XLA's intra-op
    thread pool is turned off as well (it only contends there); both must happen before JAX
    creates its backend. Returns the cores, or None (and leaves the process as it was) when
    fewer than ``count`` of the allowed cores are free.
    """
    from poil.io import try_lock

    if _claimed:
        return list(_claimed)
    directory = Path(lock_dir or tempfile.gettempdir())
    cores, files = [], []
    for core in sorted(os.sched_getaffinity(0)):
        f = try_lock(directory / f"poil-core-{core}.lock")
        if f is None:
            continue
        cores.append(core)
        files.append(f)
        if len(cores) == count:
            break
    if len(cores) < count:
        for f in files:
            f.close()  # closing releases the lock
        return None
    os.sched_setaffinity(0, cores)
    if count == 1:
        flags = os.environ.get("XLA_FLAGS", "")
        if SINGLE_THREAD_FLAG not in flags:
            os.environ["XLA_FLAGS"] = f"{flags} {SINGLE_THREAD_FLAG}".strip()
    _claimed.extend(cores)
    _lock_files.extend(files)
    return cores


class CorePool:
    """Independent work over ``items`` positions split across threads (default: the cores this
    process may use), for calls that release the GIL (MuJoCo's ``mj_step``); inline when one
    thread, or fewer than two positions per thread, would do."""

    def __init__(self, items: int, threads: int | None = None) -> None:
        from concurrent.futures import ThreadPoolExecutor

        threads = available_cores() if threads is None else threads
        self.threads = max(1, min(threads, items))
        self._pool = ThreadPoolExecutor(self.threads) if self.threads > 1 else None

    def run(self, work: Callable[[np.ndarray], None], count: int) -> None:
        """``work(positions)`` over positions ``0 .. count - 1``, a share per thread."""
        import numpy as np

        if self._pool is None or count < 2 * self.threads:
            work(np.arange(count))
        else:
            list(self._pool.map(work, np.array_split(np.arange(count), self.threads)))

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
