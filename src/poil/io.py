"""File primitives every writer shares: atomic writes, advisory locks, CSV and strict JSON
text, file hashes. The bottom layer: it imports nothing of poil's but the error type that
``check_writable`` raises, and no JAX (collection workers start without it)."""

from __future__ import annotations

import csv
import fcntl
import hashlib
import io
import json
import os
import shutil
import tarfile
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

_UMASK = os.umask(0)
os.umask(_UMASK)


def try_lock(path: Path, wait: bool = False) -> Any | None:
    """An exclusive advisory lock on ``path`` (created if missing), or None when another open
    file holds it (``wait``: block until it is free instead). The lock lasts until the returned
    file is closed (or the process exits)."""
    f = open(path, "a")  # noqa: SIM115 (the caller closes it to release the lock)
    try:
        fcntl.flock(f, fcntl.LOCK_EX if wait else fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        f.close()
        return None
    return f


def csv_text(rows: list[dict[str, Any]]) -> str:
    """Rows of equal keys as CSV text with a header ("" for no rows)."""
    if not rows:
        return ""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that a reader sees the old file or the new one, never half."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp creates 0600; give the file normal permissions
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def check_writable(path: Path, what: str) -> None:
    """Refuse, before any work, a ``path`` that could not be written: the nearest existing
    folder on its way must be a writable directory. ``what`` names the argument."""
    from poil.validation import ConfigError

    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{what} {path}: expected a directory, found a file")
    probe = path
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise ConfigError(f"{what} {path}: {probe} is a file, not a directory")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ConfigError(f"{what} {path}: {probe} is not writable")


def finite(obj: Any) -> Any:
    """``obj`` with every non-finite float (NaN, +-inf) replaced by None, so that it is valid
    JSON (``json.dumps`` would write ``NaN``, which JSON readers reject)."""
    if isinstance(obj, float | np.floating):
        return float(obj) if np.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [finite(v) for v in obj]
    return obj


def json_text(obj: Any, indent: int | None = None) -> str:
    """Valid JSON for ``obj``: non-finite floats become null (:func:`finite`)."""
    return json.dumps(finite(obj), indent=indent, allow_nan=False)


def file_sha256(path: Path) -> str:
    """The hex sha256 of a file's bytes, read in 1 MiB blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def pack_dir(path: Path) -> bytes:
    """A folder's files as one uncompressed tar (names relative to it; lock files left out):
    how a dataset or a run directory travels between cluster nodes."""
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w") as tar:
        for p in sorted(Path(path).rglob("*")):
            if p.is_file() and p.name != ".lock":
                tar.add(p, arcname=str(p.relative_to(path)), recursive=False)
    return buf.getvalue()


def unpack_dir(data: bytes, dest: Path) -> None:
    """Replace the folder ``dest`` with the files of ``pack_dir``'s tar (``replace_dir``)."""

    def fill(incoming: Path) -> None:
        with tarfile.open(fileobj=io.BytesIO(data), mode="r") as tar:
            tar.extractall(incoming, filter="data")

    replace_dir(dest, fill)


def replace_dir(dest: Path, fill: Any) -> None:
    """Replace the folder ``dest`` with one that ``fill(folder)`` fills: filled beside it
    first, so that a reader never sees a mix of the old files and the new."""
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    incoming = Path(tempfile.mkdtemp(dir=dest.parent, prefix=f".{dest.name}.in."))
    try:
        fill(incoming)
        old = None
        if dest.exists():
            old = Path(tempfile.mkdtemp(dir=dest.parent, prefix=f".{dest.name}.old."))
            os.replace(dest, old / dest.name)
        os.replace(incoming, dest)
        if old is not None:
            shutil.rmtree(old)
    except BaseException:
        shutil.rmtree(incoming, ignore_errors=True)
        raise
