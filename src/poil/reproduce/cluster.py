"""``poil reproduce --executor ray``: each group a Ray task, on a cluster whose nodes share no disk.

What moves where. The driver collects each dataset once and puts it in Ray's object store as
one tar; each node unpacks it once into a folder of its own (``node_root()``). A task trains its
group in a run directory of its node, copies it to ``--storage`` after every checkpoint when
one is given, and returns it whole (a tar) when it ends; the driver unpacks it into ``--work``
and is the only writer of ``results/``. A task whose worker process or node dies is retried by
Ray (``RETRIES``): from its last checkpoint in storage, or, without storage, from its node's own
copy when it lands on the same node and from step 0 elsewhere (the same numbers, later).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import socket
import tempfile
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

from poil.devices import ONE_CORE, CpuLayout
from poil.io import pack_dir, try_lock, unpack_dir
from poil.provenance import code_digest, numbers_versions
from poil.reproduce.data import collect_all, scaled_dataset_id
from poil.reproduce.experiments import Group, Scale
from poil.reproduce.runner import run_group
from poil.reproduce.storage import Storage, StorageSpec, write_node_record
from poil.reproduce.work import group_id
from poil.training.run_dir import RunDir
from poil.validation import ConfigError

NODE_DIR_ENV = "POIL_NODE_DIR"
"""A node's own folder for the datasets and run directories of the groups it trains (default:
``<temp dir>/poil-ray``)."""

RETRIES = 3
"""How often Ray reruns a group whose worker process or node died (Ray's default for tasks)."""

_PROBE_TIMEOUT_S = 5.0


class ClusterError(ConfigError):
    """A cluster that cannot take the work: no answer, a refused token, too few CPUs."""


def node_root() -> Path:
    return Path(os.environ.get(NODE_DIR_ENV) or Path(tempfile.gettempdir()) / "poil-ray")


def connect(address: str | None, task_cpus: int, task_gpus: float = 0.0) -> None:
    """Join the cluster at ``address`` (None: start a local instance, or keep the one already
    initialised) and check that some node has ``task_cpus`` CPUs (and ``task_gpus`` GPUs);
    ClusterError, one line, otherwise."""
    import ray

    if not ray.is_initialized():
        if address == "auto":
            _probe(resolved_auto_address(), "auto")
        elif address is not None:
            _probe(address)
        with _stderr_to(tempfile.TemporaryFile()) as captured:
            try:
                ray.init(
                    address=address,
                    include_dashboard=False,
                    log_to_driver=False,
                    logging_level="ERROR",
                )
            except ConnectionError as e:
                captured.seek(0)
                said = captured.read().decode(errors="replace") + str(e.__cause__ or "")
                if "Unauthenticated" in said or "InvalidAuthToken" in said:
                    raise ClusterError(refused_token_message(address, os.environ)) from None
                raise ClusterError(f"--address: no Ray cluster at {address} ({e})") from None
    alive = [n["Resources"] for n in ray.nodes() if n.get("Alive")]
    wanted = {"CPU": task_cpus, "GPU": task_gpus}
    if not any(all(r.get(k, 0.0) >= v for k, v in wanted.items()) for r in alive):
        short = "CPU" if not any(r.get("CPU", 0.0) >= task_cpus for r in alive) else "GPU"
        have = ", ".join(f"{r.get(short, 0.0):g}" for r in alive) or "none"
        raise ClusterError(
            f"--task-{short.lower()}s {wanted[short]:g}: no node of the Ray cluster at "
            f"{address or 'the local instance'} has that many {short}s (its nodes have {have})"
        )


TOKEN_VARS = ("RAY_AUTH_TOKEN", "RAY_AUTH_TOKEN_PATH")
"""Where a Ray client finds its token (with ``RAY_AUTH_MODE=token``)."""


def refused_token_message(address: str | None, env: Mapping[str, str]) -> str:
    """What a cluster's refusal means: this client sent no token (none of :data:`TOKEN_VARS`
    set), or sent one that is not the cluster's."""
    fix = "(RAY_AUTH_MODE=token, with RAY_AUTH_TOKEN or RAY_AUTH_TOKEN_PATH as the cluster's)"
    if not any(env.get(v) for v in TOKEN_VARS):
        return (
            f"--address: the Ray cluster at {address} wants a token and this client has none {fix}"
        )
    return f"--address: the Ray cluster at {address} refused this client's token {fix}"


def resolved_auto_address() -> str:
    """The cluster ``--address auto`` means, found as ``ray.init`` finds it (``RAY_ADDRESS``,
    the last ``ray start`` on this machine, or a Ray process running here), so that it can be
    probed first: a stale one would keep ``ray.init`` retrying for minutes."""
    from ray._private.services import get_ray_address_from_environment

    try:
        return get_ray_address_from_environment("auto", None)
    except ConnectionError:
        raise ClusterError(
            "--address auto: no Ray cluster found on this machine (no RAY_ADDRESS, no `ray "
            "start` here): give the head's HOST:PORT"
        ) from None


def _probe(address: str, given: str | None = None) -> None:
    """A TCP connection to the cluster's GCS port: an address nothing answers fails in
    seconds, where ``ray.init`` would retry for a minute. ``given``: what the user typed, where
    ``address`` was found from it (``auto``)."""
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        raise ClusterError(f"--address: expected HOST:PORT, got {address!r}")
    try:
        with socket.create_connection((host, int(port)), timeout=_PROBE_TIMEOUT_S):
            pass
    except OSError:
        found = f" ({given} found {address}: a stale Ray process or `ray start`?)" if given else ""
        raise ClusterError(f"--address: no Ray cluster at {given or address}{found}") from None


@contextlib.contextmanager
def _stderr_to(sink) -> Iterator:
    """Send this process's file descriptor 2 to ``sink`` for the block: Ray's C++ client logs
    each failed attempt there, and a refused token is told only in those lines."""
    saved = os.dup(2)
    try:
        os.dup2(sink.fileno(), 2)
        yield sink
    finally:
        os.dup2(saved, 2)
        os.close(saved)


@dataclass(frozen=True)
class NodeJob:
    """One group as a task carries it to a node."""

    group: Group
    scale: Scale
    gid: str
    dataset_id: str
    """The dataset's Minari id (``poil-reproduce/<task>/...``): the run's config names it so,
    the same on every node, so that a group retried elsewhere resumes its own run."""
    dataset_sha256: str
    node_dir: str
    """The run directory's name on the node: a hash of the driver's host and run directory, so
    that a node's copy is resumed only by the run it belongs to (not by another driver's, or
    another work directory's, group of the same id)."""
    storage: StorageSpec | None
    layout: CpuLayout | None
    pin: bool
    code: str = ""
    """The driver's poil code (``poil.provenance.code_digest``); a node must run the same."""
    versions: tuple[tuple[str, str | None], ...] = ()
    """The driver's versions of the packages that change numbers (``numbers_versions``)."""


class VersionSkewError(RuntimeError):
    """A node that runs other code, or other versions of what changes numbers, than the driver."""


def check_same_code(job: NodeJob, node: str) -> None:
    """Refuse ``job`` on ``node`` unless it runs the driver's poil code and package versions:
    one line naming the node and both, before anything is trained (another poil's numbers
    would land in the driver's store unannounced)."""
    here = code_digest()
    if job.code and here != job.code:
        raise VersionSkewError(
            f"node {node}: its poil code is {here[:16]}, the driver's {job.code[:16]} (install "
            "the driver's poil on every node: docs/cluster.md); nothing trained"
        )
    driver = dict(job.versions)
    moved = [
        f"{k} {v} (driver {driver[k]})"
        for k, v in numbers_versions().items()
        if k in driver and driver[k] != v
    ]
    if moved:
        raise VersionSkewError(
            f"node {node}: versions that change numbers differ from the driver's: "
            f"{', '.join(moved)}; nothing trained"
        )


def run_on_node(job: NodeJob, dataset: bytes) -> tuple[bytes, float]:
    """Train ``job``'s group on this node; returns its run directory (a tar) and the wall time.
    Ray resolves ``dataset`` from the object store (fetched once per node while referenced).
    A node that runs other code than the driver's refuses it (:func:`check_same_code`)."""
    check_same_code(job, socket.gethostname())
    import ray

    root = node_root()
    _unpack_dataset(dataset, job.dataset_sha256, root / "data" / job.dataset_id)
    os.environ["MINARI_DATASETS_PATH"] = str(root / "data")  # a fresh process per task
    run_dir = root / "work" / job.node_dir
    storage = None if job.storage is None else job.storage.open()
    push: Callable[[], None] | None = None
    if storage is not None:  # the authority: this node's copy may be behind it, or ahead
        if not storage.pull(job.scale.name, job.gid, run_dir) and run_dir.exists():
            shutil.rmtree(run_dir)
        push = storage.pusher(run_dir, job.scale.name, job.gid)
    run_dir.mkdir(parents=True, exist_ok=True)
    write_node_record(run_dir, ray.get_runtime_context().get_node_id())
    if push is not None:
        push()
    wall = run_group(
        job.group,
        job.scale,
        job.dataset_id,
        str(run_dir),
        job.layout,
        job.pin,
        on_checkpoint=push,
    )
    return pack_dir(run_dir), wall


def _unpack_dataset(blob: bytes, sha256: str, target: Path) -> None:
    """Unpack a dataset into ``target`` unless this node has that very dataset there already
    (tasks of one node share it; a lock keeps two from unpacking it at once)."""
    marker = target.with_name(target.name + ".sha256")
    target.parent.mkdir(parents=True, exist_ok=True)
    lock = try_lock(target.with_name(target.name + ".lock"), wait=True)
    try:
        if marker.exists() and marker.read_text() == sha256 and target.is_dir():
            return
        unpack_dir(blob, target)
        marker.write_text(sha256)
    finally:
        lock.close()


def run_on_cluster(
    todo: list[Group],
    dirs: list[str],
    scale: Scale,
    experts: Path | None,
    data_root: Path | None,
    finished: Callable[[int, float], None],
    task_cpus: int,
    pin: bool,
    storage: Storage | None,
    task_gpus: float = 0.0,
    layout: CpuLayout | None = ONE_CORE,
) -> None:
    """Train ``todo`` (run directories ``dirs`` in ``--work``) on the cluster ``connect``
    joined. The groups storage holds finished are copied back without a task (a driver rerun
    after the last one died); only the others' data is collected, here, once per dataset. A
    group that failed after Ray's retries is named at the end, after every other came back."""
    import ray

    gids = [group_id(g) for g in todo]
    left = []
    for i, gid in enumerate(gids):
        if storage is not None and storage.finished(scale.name, gid):
            storage.pull(scale.name, gid, Path(dirs[i]))
            finished(i, RunDir(dirs[i]).wall_seconds() or 0.0)
        else:
            left.append(i)
    datasets = collect_all([todo[i].cells[0] for i in left], scale, experts, data_root)
    refs: dict[str, tuple[ray.ObjectRef, str]] = {}
    for d in dict.fromkeys(datasets):
        blob = pack_dir(Path(d))
        refs[d] = (ray.put(blob), hashlib.sha256(blob).hexdigest())
    # A fresh worker process per group (max_calls=1): JAX's device count, XLA's threads and
    # the core pinning are all fixed when a process first starts JAX.
    # With GPUs, Ray gives each task its own (CUDA_VISIBLE_DEVICES), and poil then leaves the
    # CPU device count and the core pinning alone (poil.devices.will_run_on_cpu).
    task = ray.remote(num_cpus=task_cpus, num_gpus=task_gpus, max_calls=1, max_retries=RETRIES)(
        run_on_node
    )
    spec = None if storage is None else storage.spec
    pending = {}
    for i, d in zip(left, datasets, strict=True):
        ref, sha = refs[d]
        cell = todo[i].cells[0]
        where = f"{socket.gethostname()}:{Path(dirs[i]).resolve()}"
        node_dir = hashlib.sha256(where.encode()).hexdigest()[:16]
        job = NodeJob(
            todo[i],
            scale,
            gids[i],
            scaled_dataset_id(cell, scale),
            sha,
            node_dir,
            spec,
            layout,
            pin,
            code_digest(),
            tuple(numbers_versions().items()),
        )
        pending[task.remote(job, ref)] = i
    failed = []
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        for ref in done:
            i = pending.pop(ref)
            try:
                blob, wall = ray.get(ref)
            except ray.exceptions.RayError as e:
                failed.append(f"{todo[i].key}: {str(e).strip().splitlines()[-1]}")
                continue
            unpack_dir(blob, Path(dirs[i]))
            finished(i, wall)
    if failed:
        raise RuntimeError(f"{len(failed)} group(s) failed on the cluster: " + "; ".join(failed))
