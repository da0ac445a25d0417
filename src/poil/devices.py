"""How many CPU devices JAX exposes, so that members can train on every core at once.

XLA's CPU backend runs one program on about 1.3 of this machine's 2 cores (benchmarks/RESULTS.md);
as two CPU devices, each running half of the members, the same program uses both. The count has
to be set before JAX creates its backend, so ``poil``'s command line calls :func:`configure_cpu`
first thing; library users call it themselves before touching any JAX array.

``POIL_CPU_DEVICES=N`` overrides the default (the cores this process may run on); ``1`` turns
the split off.

All of it is for JAX's CPU backend: where JAX will run on a GPU (:func:`backend_is_cpu`), the
device count, core pinning and XLA's CPU thread flag are left alone.
"""

from __future__ import annotations

import os
import tempfile
import warnings
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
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


# Where JAX looks for an NVIDIA GPU before it starts its CUDA plugin (jax._src.hardware_utils).
NVIDIA_DEVICE_FILES = ("/dev/nvidia0", "/dev/nvidiactl", "/dev/dxg")
AMD_DEVICE_FILE = "/dev/kfd"  # ROCm's kernel driver


def will_run_on_cpu(
    platforms: str | None,
    plugins: Iterable[str],
    environ: Mapping[str, str],
    exists: Callable[[str], bool] = os.path.exists,
) -> bool:
    """Whether JAX's default backend will be the CPU, decided as JAX decides it but without
    starting a backend (the CPU device count must be set before one exists).

    ``platforms`` ($JAX_PLATFORMS, or ``jax_platforms`` set in code): JAX's list in priority
    order, so its first entry is the default. Unset, JAX prefers an accelerator whose plugin
    (a module of the ``jax_plugins`` namespace, ``plugins``) starts: a CUDA plugin starts where
    an NVIDIA device file exists and $CUDA_VISIBLE_DEVICES hides none of them (Ray sets it empty
    for tasks that ask for no GPU), a ROCm plugin where ROCm's driver does. A plugin that fails
    all the same falls back to the CPU with one device: slower, but the same numbers (members'
    numbers do not depend on the device count, ``poil.training.loop``). Other accelerators: name
    them in $JAX_PLATFORMS.
    """
    if platforms:
        return platforms.split(",")[0].strip() == "cpu"
    visible = environ.get("CUDA_VISIBLE_DEVICES")
    cuda_hidden = visible is not None and visible.strip() in ("", "-1")
    for name in plugins:
        if name.startswith("xla_cuda") and not cuda_hidden:
            if any(exists(f) for f in NVIDIA_DEVICE_FILES):
                return False
        elif name.startswith("xla_rocm") and exists(AMD_DEVICE_FILE):
            return False
    return True


def jax_plugins() -> list[str]:
    """The modules of the ``jax_plugins`` namespace (``xla_cuda12`` from ``poil[cuda12]``),
    listed without importing them."""
    import importlib.util
    import pkgutil

    spec = importlib.util.find_spec("jax_plugins")
    if spec is None or not spec.submodule_search_locations:
        return []
    return [m.name for m in pkgutil.iter_modules(spec.submodule_search_locations)]


def backend_is_cpu() -> bool:
    """Whether JAX runs, or once started will run, on its CPU backend (:func:`will_run_on_cpu`
    on this process's settings)."""
    import jax

    return will_run_on_cpu(jax.config.jax_platforms, jax_plugins(), os.environ)


def configure_cpu(count: int | None = None) -> int | None:
    """Expose ``count`` CPU devices (default: $POIL_CPU_DEVICES, else the available cores).

    Returns the count asked for, or None where JAX's backend will not be the CPU (nothing is
    set: the members then share the accelerator, ``poil.training.loop``). Too late (JAX's backend
    already exists) is a warning, not an error: training still runs, on the devices that exist.
    """
    import jax

    if not backend_is_cpu():
        return None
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


@dataclass(frozen=True)
class CpuLayout:
    """What of the machine decides a CPU run's numbers: the JAX CPU devices its members split
    across and the cores XLA's CPU runtime may use (it sizes its thread pools by them, and its
    reductions then round in another order; the single-thread flag alone does not undo that:
    measured, ``docs/reproducing.md``). Same seed, same layout: the same numbers on any
    machine."""

    devices: int
    xla_threads: int
    """The cores the process may use (pinned to them): XLA's threads."""

    def to_json(self) -> dict[str, int]:
        return {"cpu_devices": self.devices, "xla_threads": self.xla_threads}

    @classmethod
    def from_json(cls, record: Mapping[str, int]) -> CpuLayout:
        return cls(int(record["cpu_devices"]), int(record["xla_threads"]))

    def describe(self) -> str:
        return (
            f"{self.devices} JAX CPU device{'s' * (self.devices > 1)}, "
            f"{self.xla_threads} XLA thread{'s' * (self.xla_threads > 1)}"
        )


ONE_CORE = CpuLayout(1, 1)
"""``poil reproduce``'s layout: one core per group (the other cores take other groups)."""


def current_layout() -> CpuLayout | None:
    """This process's layout (None where JAX does not run on the CPU)."""
    import jax

    if jax.default_backend() != "cpu":
        return None
    return CpuLayout(jax.local_device_count(), available_cores())


def recorded_layout(record: Mapping) -> CpuLayout | None:
    """The layout a run's provenance (its summary, a store's group entry) records; for records
    made before poil recorded it, what their core count implies (one core: one device, one
    thread); None where neither says."""
    if record.get("layout"):
        return CpuLayout.from_json(record["layout"])
    return ONE_CORE if record.get("cpu_cores") == 1 else None


def apply_layout(layout: CpuLayout, claim: bool = True, lock_dir: str | Path | None = None) -> None:
    """Give this process ``layout`` before JAX creates its backend: pinned to as many cores as
    its threads (``claim``: cores no other poil process holds where enough are free,
    :func:`claim_cores`; else its first allowed ones), with XLA's intra-op thread pool off on
    one core, and the device count. Refuses more threads than the cores this process may
    use."""
    if not backend_is_cpu():
        return
    allowed = sorted(os.sched_getaffinity(0))
    if len(allowed) < layout.xla_threads:
        raise ValueError(
            f"the layout {layout.describe()} needs {layout.xla_threads} cores; this process "
            f"may use {len(allowed)}"
        )
    cores = claim_cores(layout.xla_threads, lock_dir) if claim else None
    if cores is None or len(cores) != layout.xla_threads:
        os.sched_setaffinity(0, allowed[: layout.xla_threads])
    flags = [f for f in os.environ.get("XLA_FLAGS", "").split() if f != SINGLE_THREAD_FLAG]
    if layout.xla_threads == 1:
        flags.append(SINGLE_THREAD_FLAG)
    os.environ["XLA_FLAGS"] = " ".join(flags)
    configure_cpu(layout.devices)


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
    fewer than ``count`` of the allowed cores are free, or when JAX will not run on the CPU
    (:func:`backend_is_cpu`): an accelerator's process needs no share of the cores, and its
    host work (dispatch, compilation, evaluation's physics threads) is better off with them all.
    """
    from poil.io import try_lock

    if not backend_is_cpu():
        return None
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
