"""A cluster node that runs other code than the driver's, or other versions of what changes
numbers, refuses the group before it trains, naming the node and both."""

from __future__ import annotations

import shutil

import pytest

from poil.provenance import code_digest, numbers_versions
from poil.reproduce.cluster import NodeJob, VersionSkewError, check_same_code, run_on_node
from poil.reproduce.experiments import SCALES, get_experiment
from poil.reproduce.model import groups


def _job(**kw) -> NodeJob:
    group = groups(get_experiment("table1_init").cells)[0]
    base = dict(
        group=group,
        scale=SCALES["smoke"],
        gid="g",
        dataset_id="d",
        dataset_sha256="s",
        node_dir="n",
        storage=None,
        layout=None,
        pin=False,
        code=code_digest(),
        versions=tuple(numbers_versions().items()),
    )
    return NodeJob(**{**base, **kw})


def test_the_digest_is_the_codes_content(tmp_path):
    import poil

    package = tmp_path / "poil"
    shutil.copytree(poil.__path__[0], package, ignore=shutil.ignore_patterns("__pycache__"))
    assert code_digest.__wrapped__(package) == code_digest()
    (package / "losses.py").write_text((package / "losses.py").read_text() + "\n# one line\n")
    assert code_digest.__wrapped__(package) != code_digest()


def test_a_node_with_other_code_refuses_before_anything_runs(tmp_path, monkeypatch):
    check_same_code(_job(), "node-a")  # the driver's own code and versions
    other = "0" * 64
    with pytest.raises(VersionSkewError) as e:
        run_on_node(_job(code=other), b"not even a dataset")
    said = str(e.value)
    assert said.startswith("node ") and f"the driver's {other[:16]}" in said
    assert f"its poil code is {code_digest()[:16]}" in said and said.endswith("nothing trained")
    versions = dict(numbers_versions())
    versions["mujoco"] = "3.0.0"
    with pytest.raises(VersionSkewError, match=r"^node node-b: versions that change numbers"):
        check_same_code(_job(versions=tuple(versions.items())), "node-b")
    with pytest.raises(VersionSkewError, match=r"mujoco [^ ]+ \(driver 3\.0\.0\)"):
        check_same_code(_job(versions=tuple(versions.items())), "node-b")
