"""Shared fixtures. Tests build their own tiny data: nothing from ../shared, no downloads."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from pathlib import Path

# Offscreen rendering for the video tests: gymnasium picks MuJoCo's GL backend when its
# renderer module is first imported, so it is chosen here, before any test imports it.
os.environ.setdefault("MUJOCO_GL", "egl")

import jax  # noqa: E402
import pytest  # noqa: E402

from poil.devices import configure_cpu  # noqa: E402

# The tests compile the same small programs many times over (a second trainer with the same
# seeds, a resumed run, a CLI subprocess): one XLA compilation cache for the whole session
# compiles each of them once. It starts empty, so every session still compiles everything it
# runs at least once. Set here for this process, through the environment for subprocesses.
_XLA_CACHE = tempfile.mkdtemp(prefix="poil-tests-xla-cache-")
atexit.register(shutil.rmtree, _XLA_CACHE, ignore_errors=True)
_CACHE_OPTIONS = {
    "jax_compilation_cache_dir": _XLA_CACHE,
    "jax_persistent_cache_min_compile_time_secs": 0,
    "jax_persistent_cache_min_entry_size_bytes": -1,
}
for _name, _value in _CACHE_OPTIONS.items():
    jax.config.update(_name, _value)
    os.environ[_name.upper()] = str(_value)

# Two CPU devices whatever the machine, so every training test also runs the member split.
# The backend starts here, so that no later configure_cpu (each `poil` command run in process
# calls one, asking for the machine's cores) changes the count: the same two devices whether
# the whole suite runs (its collection started the backend) or one folder of it.
configure_cpu(2)
jax.devices()


@pytest.fixture
def minari_root(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An empty local Minari root, set as $MINARI_DATASETS_PATH for the test."""
    root = tmp_path / "minari"
    root.mkdir()
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return root


def _demo_file(tmp_path_factory: pytest.TempPathFactory, episodes: int) -> str:
    from poil.data.loaders import save_npz
    from tests.pendulum import controller_demonstrations

    path = tmp_path_factory.mktemp("demos") / f"pendulum-{episodes}.npz"
    save_npz(controller_demonstrations(episodes=episodes), path)
    return str(path)


@pytest.fixture(scope="session")
def demo_path(tmp_path_factory: pytest.TempPathFactory) -> str:
    """One episode of tests/pendulum.py's controller as an npz file, written once a session:
    read it, or copy it before changing it."""
    return _demo_file(tmp_path_factory, 1)


@pytest.fixture(scope="session")
def two_demos_path(tmp_path_factory: pytest.TempPathFactory) -> str:
    """``demo_path`` with two episodes (seeds 0 and 1)."""
    return _demo_file(tmp_path_factory, 2)


SLOW_FIRST = (
    "tests/end_to_end/test_cluster.py",
    "tests/end_to_end/test_kills.py",
    "tests/end_to_end/test_documented_examples.py",
)
"""The files of the longest tests (real Ray clusters, real kills: one to three minutes each),
started first so that pytest-xdist's workers end together instead of one waiting on a long
test begun last. Paths from the repository's root."""


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    slow = {config.rootpath / name for name in SLOW_FIRST}
    if missing := sorted(str(path) for path in slow if not path.is_file()):
        # a file moved or renamed: said, rather than its tests silently started last
        raise pytest.UsageError(f"tests/conftest.py: SLOW_FIRST names no file at {missing}")
    items.sort(key=lambda item: item.path not in slow)  # stable: the rest in order
