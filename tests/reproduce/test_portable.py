"""Provenance anyone can rerun (``poil.reproduce.portable``): no machine path in a store,
and a store's printed command reruns as printed."""

import json
import re

from tests import ROOT, TESTS
from tests.expert_files import hopper_experts


def test_provenance_holds_no_machine_path():
    """Every store's commands, run directories and datasets are relative to the repository or
    named by their role (<work>, <data-root>): commands anyone can rerun."""
    import shlex

    from poil.reproduce.portable import portable_command, portable_path

    assert portable_path("/x/runs/reproduce/full/abc123") == "<work>/full/abc123"
    assert portable_path("/home/u/.minari/datasets/poil-reproduce/door/d-v0") == (
        "<data-root>/poil-reproduce/door/d-v0"
    )
    assert portable_command("poil reproduce t --work /w/runs --data-root /d --results r") == (
        "poil reproduce t --work WORK_DIR --data-root DATA_ROOT --results r"
    )
    assert portable_command("poil reproduce t --experts ../shared/experts") == (
        "poil reproduce t --experts EXPERTS_DIR"  # the reader's own, wherever ours was
    )
    results = ROOT / "results"
    for prov_path in results.glob("*/*/provenance.json"):
        prov = json.loads(prov_path.read_text())
        words = [w for c in prov["commands"] for w in shlex.split(c)]
        paths = [e.get(k, "") for e in prov["groups"].values() for k in ("run_dir", "dataset")]
        for value in words + paths:
            assert not value.startswith(("/", "..")), (prov_path, value)


def test_a_stores_printed_command_reruns_as_printed(tmp_path):
    """The "Made with" line of a store made with every folder given outside the repository
    names each folder's flag by its role; the reader's own folders put in, it runs (a fresh
    process, as a shell would) and finds the store complete. That pass, which trains nothing,
    adds no command."""
    import shlex
    import subprocess
    import sys

    experts = hopper_experts(tmp_path)
    folders = {"--experts": experts, "--work": tmp_path / "work"}
    folders |= {"--results": tmp_path / "results", "--data-root": tmp_path / "minari"}
    tiny = [sys.executable, str(TESTS / "kill_target.py")]  # poil reproduce tiny
    given = ["--methods", "BC", *(w for flag, path in folders.items() for w in (flag, str(path)))]
    subprocess.run([*tiny, *given], check=True, capture_output=True)
    store = tmp_path / "results" / "tiny" / "smoke"
    (printed,) = re.findall(r"Made with `([^`]*)`", (store / "table.md").read_text())
    assert printed == (
        "poil reproduce tiny --scale smoke --no-progress --methods BC --experts EXPERTS_DIR "
        "--work WORK_DIR --results RESULTS_DIR --data-root DATA_ROOT"
    )
    roles = {"EXPERTS_DIR": "--experts", "WORK_DIR": "--work", "RESULTS_DIR": "--results"}
    roles["DATA_ROOT"] = "--data-root"
    words = [str(folders[roles[w]]) if w in roles else w for w in shlex.split(printed)]
    prefix = ["poil", "reproduce", "tiny", "--scale", "smoke", "--no-progress"]
    assert words[: len(prefix)] == prefix  # what kill_target.py puts before its arguments
    before = (store / "results.csv").read_text()
    subprocess.run([*tiny, *words[len(prefix) :]], check=True, capture_output=True)
    assert (store / "results.csv").read_text() == before
    assert json.loads((store / "provenance.json").read_text())["commands"] == [printed]
    assert re.findall(r"Made with `([^`]*)`", (store / "table.md").read_text()) == [printed]
