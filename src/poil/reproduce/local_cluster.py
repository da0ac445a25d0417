"""A Ray cluster of several nodes on this one machine, whose worker nodes share no disk with
the driver: how the tests and ``benchmarks/ray_scaling.py`` run ``poil reproduce --executor
ray`` as it runs on a real cluster, with the commands ``docs/cluster.md`` gives.

Each node is a real ``ray start`` (a head, then nodes joined with ``--address``), with token
authentication on, listening on 127.0.0.1 only. Ray advertises the machine's network address
even when told 127.0.0.1, so the whole cluster must live in a network namespace of its own:
run the program that uses this module under ``unshare -n`` (``private_network_command``). A
worker node gets a mount namespace of its own too, with an empty tmpfs over each folder it must
not see (as a cloud node has its own disk). Both need root; ``why_unavailable`` says what is
missing. Nodes are stopped by killing their processes (``ray stop`` would stop every Ray
process on the machine, other clusters' too).
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

HEALTH_CHECK_ENV = {"RAY_health_check_period_ms": "500", "RAY_health_check_failure_threshold": "4"}
"""A lost node is declared dead after about 2 s instead of Ray's default 15 (the kill tests)."""


def why_unavailable() -> str | None:
    """Why a local cluster cannot be started here (None: it can)."""
    if os.geteuid() != 0:
        return "needs root (network and mount namespaces: unshare -n, unshare --mount)"
    for tool in ("unshare", "ip", "mount"):
        if shutil.which(tool) is None:
            return f"needs {tool} on PATH"
    probe = subprocess.run(["unshare", "-n", "--mount", "true"], capture_output=True)
    if probe.returncode != 0:
        return f"unshare refused here: {probe.stderr.decode().strip()}"
    return None


def private_network_command(argv: list[str]) -> list[str]:
    """``argv`` run in a new network namespace with its loopback up."""
    script = 'ip link set lo up && exec "$@"'
    return ["unshare", "-n", "sh", "-c", script, "sh", *argv]


def ray_bin() -> str:
    """The ``ray`` command of this interpreter's environment."""
    return str(Path(sys.executable).with_name("ray"))


NODE_MARK = "POIL_LOCAL_CLUSTER_NODE"
"""Set in each node's environment, which every process of the node inherits (Ray starts some
in sessions of their own, out of the node's process group): how ``Node.kill`` finds them."""


@dataclass
class Node:
    name: str
    process: subprocess.Popen
    command: list[str]
    mark: str

    def kill(self) -> None:
        """SIGKILL every process of the node (raylet, object store, workers): a lost machine."""
        for pid in processes_marked(self.mark):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        self.process.wait()


def processes_marked(mark: str) -> list[int]:
    """The processes whose environment holds ``NODE_MARK=mark``."""
    wanted = f"{NODE_MARK}={mark}".encode()
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            environ = (entry / "environ").read_bytes()
        except OSError:  # gone, or not ours to read
            continue
        if wanted in environ.split(b"\0"):
            found.append(int(entry.name))
    return found


@dataclass
class LocalCluster:
    port: int = 6390
    token: str = field(default_factory=lambda: secrets.token_hex(16))
    temp_dir: Path = field(default_factory=lambda: Path(tempfile.mkdtemp(prefix="ray-")))
    """Short, for Ray's socket paths (a Unix socket path holds at most 107 bytes)."""
    env: dict[str, str] = field(default_factory=dict)
    """More environment for every node (credentials, for instance)."""
    nodes: list[Node] = field(default_factory=list)

    @property
    def address(self) -> str:
        return f"127.0.0.1:{self.port}"

    def environ(self) -> dict[str, str]:
        """What a client of this cluster (the driver) and every node run with."""
        return {
            **os.environ,
            "RAY_AUTH_MODE": "token",
            "RAY_AUTH_TOKEN": self.token,
            "RAY_worker_niceness": "0",
            **HEALTH_CHECK_ENV,
            **self.env,
        }

    def head_command(self, cpus: int) -> list[str]:
        return [
            ray_bin(),
            "start",
            "--head",
            "--node-ip-address",
            "127.0.0.1",
            "--port",
            str(self.port),
            "--num-cpus",
            str(cpus),
            "--temp-dir",
            str(self.temp_dir),
            "--include-dashboard",
            "false",
            "--disable-usage-stats",
            "--block",
        ]

    def node_command(self, cpus: int) -> list[str]:
        return [
            ray_bin(),
            "start",
            "--address",
            self.address,
            "--node-ip-address",
            "127.0.0.1",
            "--num-cpus",
            str(cpus),
            "--disable-usage-stats",
            "--block",
        ]

    def start_head(self, cpus: int, cores: str | None = None) -> Node:
        """The head node; ``cores`` (``taskset -c``'s list): the only cores its processes may
        use, as if the node were a machine of that many cores."""
        return self._start("head", _on(cores, self.head_command(cpus)), expected=1)

    def add_node(self, cpus: int, hide: list[Path] = (), cores: str | None = None) -> Node:
        """A worker node that sees an empty folder at each of ``hide`` (its own disk)."""
        mounts = "".join(f"mount -t tmpfs tmpfs {_quote(p)} && " for p in hide)
        wrapped = [
            "unshare",
            "--mount",
            "--propagation",
            "private",
            "sh",
            "-c",
            f'{mounts}exec "$@"',
            "sh",
            *_on(cores, self.node_command(cpus)),
        ]
        return self._start(f"node{len(self.nodes)}", wrapped, expected=len(self.nodes) + 1)

    def _start(self, name: str, command: list[str], expected: int) -> Node:
        log = open(self.temp_dir / f"{name}.log", "wb")  # noqa: SIM115 (the node's lifetime)
        mark = f"{self.token[:8]}-{name}"
        process = subprocess.Popen(
            command,
            env={**self.environ(), NODE_MARK: mark},
            stdout=log,
            stderr=log,
            start_new_session=True,
        )
        node = Node(name, process, command, mark)
        self.nodes.append(node)
        self.wait_for_nodes(expected)
        return node

    def wait_for_nodes(self, count: int, timeout_s: float = 60.0) -> None:
        """Until ``count`` nodes are alive (``ray status``-like, through a short-lived client)."""
        probe = (
            "import ray, sys; ray.init(address=sys.argv[1], logging_level='ERROR'); "
            "print(sum(n['Alive'] for n in ray.nodes()))"
        )
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for n in self.nodes:
                if n.process.poll() is not None:
                    log = (self.temp_dir / f"{n.name}.log").read_text(errors="replace")
                    raise RuntimeError(f"ray node {n.name} exited: {log[-2000:]}")
            out = subprocess.run(
                [sys.executable, "-c", probe, self.address],
                env=self.environ(),
                capture_output=True,
                text=True,
            )
            if out.returncode == 0 and out.stdout.strip().splitlines()[-1:] == [str(count)]:
                return
            time.sleep(0.5)
        raise TimeoutError(f"{count} Ray node(s) not alive after {timeout_s:.0f} s")

    def stop(self) -> None:
        for node in reversed(self.nodes):
            node.kill()
        self.nodes.clear()
        shutil.rmtree(self.temp_dir, ignore_errors=True)

    def __enter__(self) -> LocalCluster:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def _on(cores: str | None, command: list[str]) -> list[str]:
    return command if cores is None else ["taskset", "-c", cores, *command]


def _quote(path: Path) -> str:
    import shlex

    return shlex.quote(str(path))
