"""Run directories in storage every node of a cluster reaches (``poil reproduce --storage``): a
local folder, ``file://...``, ``s3://bucket/prefix`` or any other fsspec URL.

Storage holds ``<root>/<scale>/<group id>/``, the files of the group's run directory. Only the
node training a group writes it (Ray runs a group once at a time), after every checkpoint, in
the order the run directory itself was written (the record first, the checkpoint before the
files rewritten from it, the summary last: ``poil.training.run_dir``): a node lost mid-copy leaves
what a process killed mid-write leaves in a local run directory, which a resume already
handles. A group is finished in storage when its summary is there.
"""

from __future__ import annotations

import json
import os
import socket
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from poil.io import atomic_write_text, replace_dir
from poil.training.run_dir import CONFIG_FILE, PREPARED_FILE, SUMMARY_FILE, TIMING_FILE
from poil.validation import ConfigError

NODE_FILE = "node.json"
"""Which node trains the group (host, Ray node id, process, when it started): written by the
worker into the run directory, so ``poil status --storage`` can say where a group runs."""

STATUS_FILES = (TIMING_FILE, SUMMARY_FILE, NODE_FILE, PREPARED_FILE)
"""What ``poil status`` reads of a run directory: copied from storage without the checkpoints."""

_FIRST, _LAST = (CONFIG_FILE,), (SUMMARY_FILE,)


class StorageError(ConfigError):
    """Storage that cannot be used: an unknown scheme, a missing bucket, refused writes."""


@dataclass(frozen=True)
class StorageSpec:
    """``--storage URI`` with its ``--storage-options`` (fsspec keyword arguments): what a
    worker needs to open the same storage (a filesystem object does not travel well)."""

    uri: str
    options: dict[str, Any] = field(default_factory=dict)

    def open(self) -> Storage:
        return Storage(self)


def parse_options(text: str | None) -> dict[str, Any]:
    """``--storage-options``: a JSON object of fsspec keyword arguments."""
    if text is None:
        return {}
    try:
        options = json.loads(text)
    except ValueError as e:
        raise StorageError(f"--storage-options: expected a JSON object, got {text!r} ({e})") from e
    if not isinstance(options, dict):
        raise StorageError(f"--storage-options: expected a JSON object, got {text!r}")
    return options


class Storage:
    def __init__(self, spec: StorageSpec) -> None:
        import fsspec

        self.spec = spec
        protocol = fsspec.core.split_protocol(spec.uri)[0] or "file"
        try:
            fsspec.get_filesystem_class(protocol)
        except ValueError:
            raise StorageError(
                f"--storage {spec.uri}: unknown scheme {protocol!r} (expected a folder, "
                "file://, s3://bucket/prefix or another fsspec protocol)"
            ) from None
        except ImportError as e:
            raise StorageError(f"--storage {spec.uri}: {protocol}:// needs a package ({e})") from e
        options = dict(spec.options)
        if protocol in ("file", "local"):
            # Folders made as files are written; an object store has none to make (and
            # s3fs's makedirs would create a bucket that is missing, where a probe should fail).
            options.setdefault("auto_mkdir", True)
        self.fs, root = fsspec.core.url_to_fs(spec.uri, **options)
        self.local = protocol in ("file", "local")
        self.root = root.rstrip("/")

    def __repr__(self) -> str:
        return f"Storage({self.spec.uri!r})"

    def path(self, *parts: str) -> str:
        return "/".join((self.root, *parts))

    def probe(self) -> None:
        """Write, read back and delete a small object under the root: a bucket that does not
        exist, credentials that are refused or a read-only folder fail here, before any work."""
        probe = self.path(f".poil-probe-{uuid.uuid4().hex}")
        payload = b"poil storage probe"
        try:
            with self.fs.open(probe, "wb") as f:
                f.write(payload)
            with self.fs.open(probe, "rb") as f:
                if f.read() != payload:
                    raise OSError("the probe read back different bytes")
            self.fs.rm(probe)
        except Exception as e:  # OSError, and botocore's errors, which are not OSErrors
            raise StorageError(
                f"--storage {self.spec.uri}: cannot write there ({_reason(e)})"
            ) from e

    def read_probe(self) -> None:
        """List the root without writing anything (``poil status`` only reads): a missing
        bucket or folder, one that holds nothing (a mistyped prefix), refused credentials or an
        endpoint nothing answers fail here, one line each."""
        try:
            names = self.fs.ls(self.root, detail=False)
        except FileNotFoundError:
            names = []
        except Exception as e:  # OSError, and botocore's errors, which are not OSErrors
            raise StorageError(
                f"--storage {self.spec.uri}: cannot read there ({_reason(e)})"
            ) from e
        if not names:
            raise StorageError(
                f"--storage {self.spec.uri}: no such bucket or folder, or nothing in it yet (no "
                "run directory of `poil reproduce --storage`): a mistyped name?"
            )

    def finished(self, scale: str, gid: str) -> bool:
        return SUMMARY_FILE in self._names(self.path(scale, gid))

    def pull(self, scale: str, gid: str, local: Path) -> bool:
        """Replace ``local`` with the group's run directory in storage; False (``local``
        untouched) when storage has none yet. Storage is the authority: a node's own copy may
        be behind it (the group moved to another node and back) or ahead of it (a copy cut off)."""
        remote = self.path(scale, gid)
        names = self._names(remote)
        if CONFIG_FILE not in names:
            return False

        def fill(incoming: Path) -> None:
            for name in names:
                self.fs.get(f"{remote}/{name}", str(incoming / name))

        replace_dir(local, fill)
        return True

    def pusher(self, local: Path, scale: str, gid: str) -> Pusher:
        return Pusher(self, local, self.path(scale, gid))

    def status_view(self, scale: str, gids: list[str], view: Path) -> None:
        """Copy what ``poil status`` reads of each group (``STATUS_FILES``) into
        ``view/<scale>/<gid>``, keeping the files' modification times (status reads a started
        group's idle time from them)."""
        for gid in gids:
            remote = self.path(scale, gid)
            names = self._names(remote)
            for name in (n for n in STATUS_FILES if n in names):
                src = f"{remote}/{name}"
                try:
                    info = self.fs.info(src)
                except FileNotFoundError:  # deleted since it was listed
                    continue
                dest = view / scale / gid / name
                dest.parent.mkdir(parents=True, exist_ok=True)
                if name.endswith(".npz"):  # status asks only whether it exists
                    dest.touch()
                else:
                    self.fs.get(src, str(dest))
                if (mtime := _mtime(info)) is not None:
                    os.utime(dest, (mtime, mtime))

    def _names(self, remote: str) -> list[str]:
        """The files of a storage folder as they are now (fsspec caches listings: s3fs would
        answer with the first one it saw)."""
        self.fs.invalidate_cache(remote)
        try:
            entries = self.fs.ls(remote, detail=True)
        except FileNotFoundError:
            return []
        names = [e["name"].rstrip("/").rsplit("/", 1)[-1] for e in entries if e["type"] == "file"]
        return [n for n in names if not n.endswith(".part")]  # a copy a lost node cut off


class Pusher:
    """Copies a run directory's changed files to storage, in the order of ``_ordered``."""

    def __init__(self, storage: Storage, local: Path, remote: str) -> None:
        self.storage, self.local, self.remote = storage, local, remote
        self.sent: dict[str, tuple[int, int]] = {}

    def __call__(self) -> None:
        fs = self.storage.fs
        for path in _ordered(self.local):
            stat = path.stat()
            mark = (stat.st_size, stat.st_mtime_ns)
            if self.sent.get(path.name) != mark:
                target = f"{self.remote}/{path.name}"
                if self.storage.local:  # a rename, so that a reader never sees half a file
                    fs.put_file(str(path), f"{target}.part")
                    fs.mv(f"{target}.part", target)
                else:  # an object store's PUT is whole or nothing
                    fs.put_file(str(path), target)
                self.sent[path.name] = mark


def _ordered(run_dir: Path) -> list[Path]:
    # Dot files are the run's lock and atomic writes in progress.
    files = [p for p in run_dir.iterdir() if p.is_file() and not p.name.startswith(".")]

    def rank(p: Path) -> tuple[int, int]:
        # The run writes the checkpoint before what it rewrites from it (policies, metrics,
        # evaluations); copying in the order of modification keeps that order.
        first = 0 if p.name in _FIRST else 2 if p.name in _LAST else 1
        return first, p.stat().st_mtime_ns

    return sorted(files, key=rank)


def write_node_record(run_dir: Path, node_id: str | None) -> None:
    record = {
        "host": socket.gethostname(),
        "node_id": node_id,
        "pid": os.getpid(),
        "started": time.time(),
    }
    atomic_write_text(run_dir / NODE_FILE, json.dumps(record))


def read_node_record(run_dir: Path) -> dict[str, Any] | None:
    path = run_dir / NODE_FILE
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def node_name(record: dict[str, Any]) -> str:
    """A node as ``poil status`` names it: its host and the start of its Ray node id."""
    node_id = record.get("node_id") or ""
    return f"{record.get('host', '?')} (node {node_id[:8]})" if node_id else record.get("host", "?")


def _mtime(info: dict[str, Any]) -> float | None:
    for key in ("mtime", "LastModified", "last_modified", "created"):
        value = info.get(key)
        if value is None:
            continue
        if hasattr(value, "timestamp"):
            return float(value.timestamp())
        try:
            return float(value)
        except (TypeError, ValueError):
            continue
    return None


def _reason(e: BaseException) -> str:
    text = str(e).strip() or type(e).__name__
    return text.splitlines()[0][:300]
