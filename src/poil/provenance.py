"""What produced a result: package versions (reward- and dynamics-changing ones first), commit."""

from __future__ import annotations

import functools
import hashlib
import os
import platform
import subprocess
from importlib import metadata
from pathlib import Path

PINNED = ("gymnasium", "gymnasium-robotics", "mujoco", "minari")
OTHERS = ("poil", "jax", "jaxlib", "flax", "optax", "numpy", "h5py")


def package_versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in (*PINNED, *OTHERS):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


NUMBERS_PACKAGES = (*PINNED, "jax", "jaxlib", "flax", "optax", "numpy")
"""The packages whose versions change a run's numbers (environments' rewards and dynamics, the
computation): a cluster node must have the driver's."""


@functools.cache
def code_digest(package: Path | None = None) -> str:
    """sha256 of poil's code as installed here: every file of the package (``package``, default
    this one) but compiled caches, by path and content. A commit names a checkout; this names
    the code whichever way it was installed (a wheel, an editable checkout, a node's copy)."""
    root = package or Path(__file__).resolve().parent
    h = hashlib.sha256()
    for path in sorted(p for p in root.rglob("*") if p.is_file()):
        if "__pycache__" in path.parts or path.suffix == ".pyc":
            continue
        h.update(path.relative_to(root).as_posix().encode() + b"\0")
        h.update(hashlib.sha256(path.read_bytes()).digest())
    return h.hexdigest()


def numbers_versions() -> dict[str, str | None]:
    """The versions of :data:`NUMBERS_PACKAGES` installed here."""
    versions = package_versions()
    return {k: versions[k] for k in NUMBERS_PACKAGES}


def git_commit() -> str | None:
    """The commit of the poil checkout this code runs from, if it is one (with '+dirty' when
    its code or pyproject.toml has uncommitted changes)."""
    here = Path(__file__).resolve().parent
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5
        )
        if commit.returncode != 0:
            return None
        dirty = subprocess.run(
            # The code only: results/ and docs change while runs go on.
            [
                "git",
                "status",
                "--porcelain",
                "--untracked-files=no",
                "--",
                ":/src",
                ":/pyproject.toml",
            ],
            cwd=here,
            capture_output=True,
            text=True,
            timeout=5,
        )
        return commit.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


VECTOR_ISAS = ("avx512f", "avx2", "avx", "sse4_2")
"""The x86 vector extensions named in a record, widest first: XLA's CPU code and oneDNN's
kernels pick theirs by what the processor has, and round differently with another width."""


def cpu_description() -> dict[str, str | None]:
    """The processor's model and its widest vector extension (Linux's /proc/cpuinfo; None
    where it cannot be read)."""
    model = isa = None
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return {"model": platform.processor() or None, "vector_isa": None}
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key.strip() == "model name" and model is None:
            model = value.strip()
        elif key.strip() == "flags" and isa is None:
            flags = set(value.split())
            isa = next((f for f in VECTOR_ISAS if f in flags), None)
    return {"model": model, "vector_isa": isa}


def provenance() -> dict:
    import jax

    from poil.devices import available_cores, current_layout

    # XLA's CPU matmuls round differently with another intra-op thread count (the cores this
    # process may use) or XLA_FLAGS: same seed, same numbers holds for the same layout.
    return {
        "versions": package_versions(),
        "poil_commit": git_commit(),
        "poil_code": code_digest(),
        "devices": [str(d) for d in jax.local_devices()],
        "cpu_cores": available_cores(),
        "cpu": cpu_description(),
        "xla_flags": " ".join(os.environ.get("XLA_FLAGS", "").split()),
        "layout": None if (layout := current_layout()) is None else layout.to_json(),
    }
