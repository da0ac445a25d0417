"""docs/python.md's example runs verbatim, on a D4RL-layout file of the embedded Hopper expert's
episodes; the command-line block after it on the runs it made."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from poil.data.loaders import load_dataset
from tests import ROOT
from tests.d4rl_file import write_d4rl

DOC = ROOT / "docs" / "python.md"


def blocks(language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", DOC.read_text(), re.S)


@pytest.mark.slow
def test_the_example_runs_as_written_and_the_commands_after_it(tmp_path, monkeypatch, capsys):
    example = blocks("python")[0]
    assert 'poil.load_dataset("hopper-expert.hdf5")' in example
    data = load_dataset("embedded:hopper")
    write_d4rl(data, tmp_path / "hopper-expert.hdf5")
    assert load_dataset(str(tmp_path / "hopper-expert.hdf5")).digest() == data.digest()
    monkeypatch.chdir(tmp_path)
    exec(compile(example, str(DOC), "exec"), {})
    printed = capsys.readouterr().out
    assert printed.startswith("ExpertDataset(hopper-expert.hdf5: 10 episode(s), ")
    assert "| method | slices |" not in printed  # a DataFrame, printed as one
    assert "POIL" in printed and "BC" in printed and "iqm" in printed
    assert (tmp_path / "hopper.png").stat().st_size > 1000
    assert (tmp_path / "hopper-poil.npz").is_file()

    (commands,) = blocks("bash")
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}"}
    out = subprocess.run(
        ["bash", "-e", "-c", commands], capture_output=True, text=True, cwd=tmp_path, env=env
    )
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[2] == "| method | slices | IQM [95% CI] | P(> hopper-poil) [95% CI] |"
    assert lines[4].startswith("| hopper-poil | 1 | ") and lines[5].startswith("| hopper-bc | 1 | ")
    assert lines[-1].endswith("hopper.png")
