"""scripts/gpu_check.sh rehearsed without a GPU, so that its first run on one is not its first run.

The stand-in for the lent image: an interpreter that sees this environment's distributions
except those the image lacks (scripts/gpu_image.txt names what it holds), a fake
``nvidia-smi``, and the wheels the check carries, made here from this environment's own
installed files (nothing downloaded). ``BACKEND=cpu`` lets it past the GPU test; everything
before it (finding the image's JAX, installing with ``--no-index --no-deps --target``,
checking every version poil relies on) and after it (the GPU tests, which skip) runs as there.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import zipfile
from importlib import metadata
from pathlib import Path

import pytest
from packaging.utils import canonicalize_name

from tests import ROOT

SCRIPT = ROOT / "scripts" / "gpu_check.sh"
IMAGE = ROOT / "scripts" / "gpu_image.txt"


def _requirements_module():
    spec = importlib.util.spec_from_file_location(
        "gpu_requirements", SCRIPT.with_name("gpu_requirements.py")
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _installed_requires(name: str) -> list[str] | None:
    try:
        return metadata.requires(name) or []
    except metadata.PackageNotFoundError:
        return None


def _wheel_from_installed(dist: metadata.Distribution, folder: Path) -> Path:
    """A wheel of an installed distribution: its files as RECORD lists them (scripts outside
    site-packages left out), tagged for any platform, as pip installs it."""
    name = dist.metadata["Name"].replace("-", "_")
    path = folder / f"{name}-{dist.version}-py3-none-any.whl"
    with zipfile.ZipFile(path, "w") as z:
        for file in dist.files or []:
            if file.parts[0] != ".." and (located := Path(dist.locate_file(file))).is_file():
                z.write(located, str(file))
    return path


@pytest.fixture(scope="module")
def image(tmp_path_factory):
    """(environment for the check, the carried distributions' names)."""
    root = tmp_path_factory.mktemp("image")
    carried = _requirements_module().reach(
        _installed_requires, _requirements_module().held_names(IMAGE)
    )
    assert {"gymnasium", "mujoco", "minari", "tyro"} <= set(carried)
    assert not {"jax", "jaxlib", "flax", "numpy"} & set(carried)  # the image's own

    wheels, site, bin_ = root / "wheels", root / "site", root / "bin"
    for folder in (wheels, site, bin_):
        folder.mkdir()
    left_out = set(carried) | {"poil"}
    kept: dict[str, Path] = {}  # a site-packages entry's name -> where it is
    dropped: set[str] = set()
    for dist in metadata.distributions():
        name = canonicalize_name(dist.metadata["Name"])
        if name in carried:
            _wheel_from_installed(dist, wheels)
        tops = {f.parts[0] for f in dist.files or [] if f.parts[0] != ".."}
        if name in left_out:
            dropped |= tops
        else:
            kept.update((t, Path(dist.locate_file(t))) for t in tops)
    for entry, where in kept.items():
        if entry not in dropped and where.exists() and not entry.endswith(".pth"):
            (site / entry).symlink_to(where)
    # The image's python3: this interpreter without its site-packages, seeing the farm instead.
    python = bin_ / "python3"
    path = f'PYTHONPATH="${{PYTHONPATH:+$PYTHONPATH:}}{site}"'
    python.write_text(f'#!/bin/sh\n{path} exec {sys.executable} -S "$@"\n')
    (bin_ / "nvidia-smi").write_text("#!/bin/sh\necho 'NVIDIA-SMI (a stand-in: no GPU here)'\n")
    for tool in bin_.iterdir():
        tool.chmod(0o755)
    env = {
        **{k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")},
        "PATH": f"{bin_}:{os.environ['PATH']}",
        "PYTHON": str(python),
        "WHEELS": str(wheels),
        "BACKEND": "cpu",
        "MEMBERS": "",
        "BUDGET": "300",
    }
    return env, carried


def _check(env: dict, tmp_path: Path, **settings: str) -> subprocess.CompletedProcess:
    env = {**env, "OUT": str(tmp_path / "out"), "SITE": str(tmp_path / "site"), **settings}
    return subprocess.run(
        [str(SCRIPT)], env=env, capture_output=True, text=True, timeout=600, cwd=tmp_path
    )


def test_the_stand_in_image_lacks_what_the_check_carries(image):
    env, _ = image
    probe = "import importlib.util as u; print(*(u.find_spec(m) is None for m in %r))"
    out = subprocess.run(
        [env["PYTHON"], "-c", probe % (["gymnasium", "mujoco", "minari", "tyro", "jax", "flax"],)],
        env=env,
        capture_output=True,
        text=True,
    )
    assert out.stdout.split() == ["True"] * 4 + ["False"] * 2, out


def test_the_check_runs_end_to_end_on_the_stand_in_image(image, tmp_path):
    env, carried = image
    done = _check(env, tmp_path)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    summary = (tmp_path / "out" / "summary.txt").read_text()
    assert "install: exit status 0" in summary and "backend: exit status 0" in summary
    assert "gpu-tests: exit status 0" in summary and "failed: none" in summary
    assert '"gymnasium": "1.4.0"' in summary  # pinned versions, from the carried wheels
    installed = {
        canonicalize_name(p.name.split("-")[0]) for p in (tmp_path / "site").glob("*.dist-info")
    }
    assert set(carried) <= installed
    # The GPU tests ran (and skipped, on a CPU): collected from the checkout, not absent.
    assert "skipped" in (tmp_path / "out" / "gpu-tests.log").read_text()


def test_a_version_the_image_lacks_stops_the_check_naming_it(image, tmp_path):
    env, _ = image
    wheels = tmp_path / "wheels"
    wheels.mkdir()
    for wheel in Path(env["WHEELS"]).glob("*.whl"):
        if not wheel.name.startswith("tyro-"):
            (wheels / wheel.name).symlink_to(wheel)
    done = _check(env, tmp_path, WHEELS=str(wheels))
    assert done.returncode == 2
    assert "poil needs tyro" in done.stdout and "tyro is not installed" in done.stdout
    assert "carry those wheels too" in done.stderr


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"PATH": "/usr/bin:/bin"}, "no nvidia-smi here"),
        ({"WHEELS": "/nonexistent"}, "no wheels in /nonexistent"),
        ({"BACKEND": "gpu"}, "has no CUDA plugin"),
    ],
)
def test_what_the_check_cannot_use_is_refused_in_one_line(image, tmp_path, settings, message):
    env, _ = image
    done = _check(env, tmp_path, **settings)
    assert done.returncode == 2 and message in done.stderr, done.stderr
