"""The shell entry points under scripts/: reproduce_paper.sh's queue names what exists, and
its --status reads without running anything."""

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

from tests import ROOT

SCRIPTS = ROOT / "scripts"


def _queue_calls() -> list[tuple[str, str, tuple[str, ...]]]:
    """(experiment, scale, methods) of each `poil reproduce` in reproduce_paper.sh's queue."""
    text = (SCRIPTS / "reproduce_paper.sh").read_text()
    queue = text[text.index("queue() {") : text.index("\n}\n", text.index("queue() {"))]
    variables = dict(re.findall(r'local (\w+)="([^"]*)"', queue))
    calls = []
    for line in re.sub(r"\\\n\s*", " ", queue).splitlines():
        if '"${poil[@]}" reproduce' not in line:
            continue
        line = line.split("#")[0].replace('"${common[@]}"', "").replace('"${poil[@]}"', "")
        for name, value in variables.items():
            line = line.replace(f"${name}", value)
        words = shlex.split(line)
        assert words[0] == "reproduce", line
        methods = tuple(words[words.index("--methods") + 1 :]) if "--methods" in words else ()
        calls.append((words[1], words[words.index("--scale") + 1], methods))
    return calls


def test_the_paper_queue_names_known_experiments_scales_and_methods():
    """A name the queue gets wrong stops every lane (the script runs under set -e)."""
    from poil.reproduce.experiments import SCALES, get_experiment, groups
    from poil.reproduce.runner import select

    calls = _queue_calls()
    assert len(calls) >= 8 and {c[0] for c in calls} >= {"table1", "table2", "table3", "table4"}
    for experiment, scale, methods in calls:
        assert scale in SCALES
        exp = get_experiment(experiment)
        assert select(groups(exp.cells), exp.name, (), methods)  # raises on an unknown method


def test_the_paper_queue_reports_where_each_experiment_stands(tmp_path):
    """--status: one `poil status` line per experiment and scale of the queue, then one over
    all of them; nothing run."""
    work = tmp_path / "work"
    out = subprocess.run(
        [str(SCRIPTS / "reproduce_paper.sh"), "--status"],
        # The poil of the interpreter running the tests (make test-newer's is not .venv's).
        env={**os.environ, "WORK": str(work), "POIL": str(Path(sys.executable).parent / "poil")},
        capture_output=True,
        text=True,
        check=True,
    ).stdout.splitlines()
    expected = list(dict.fromkeys((e, s) for e, s, _ in _queue_calls()))
    *lines, total = out
    assert [tuple(line.split(":")[0].split(" at scale ")) for line in lines] == expected
    assert all(" groups done " in line for line in lines) and not work.exists()
    assert total.startswith(f"All {len(expected)} experiments: ")  # and the whole queue's line
