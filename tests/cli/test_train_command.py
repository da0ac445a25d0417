"""``poil train`` stopped by Ctrl-C, extended with a larger --steps; ``poil --version``."""

from __future__ import annotations

import json
import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import poil
from poil.cli import main
from tests.pendulum import train_args

ROOT = Path(__file__).resolve().parents[2]
POIL = (
    "import signal, sys\n"
    # Python's own SIGINT handler, even where the test runner's parent ignores SIGINT
    "signal.signal(signal.SIGINT, signal.default_int_handler)\n"
    "from poil.cli import main\n"
    "main(sys.argv[1:])\n"
)


def test_ctrl_c_ends_with_one_line_naming_the_command_that_resumes(demo_path, tmp_path):
    out = tmp_path / "run"
    args = train_args(demo_path, out)
    args[args.index("--steps") + 1] = "1000000"  # far more than the test waits for
    proc = subprocess.Popen(
        [sys.executable, "-c", POIL, *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 120
        while not (out / "checkpoint.npz").exists():  # training has started
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no checkpoint in 120 s"
            time.sleep(0.2)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    found = re.fullmatch(
        r"poil: interrupted at step (\d+) of 1000000 \(last checkpoint: step (\d+), in (.+)\): "
        r"`(.+)` continues",
        last,
    )
    assert found, last
    step, saved, where, command = found.groups()
    assert 20 <= int(saved) <= int(step) and int(saved) % 20 == 0
    assert where == str(out)
    assert shlex.split(command) == ["poil", *args, "--resume"]  # the same command, resumed


def test_a_finished_run_goes_on_with_a_larger_steps_and_resume(demo_path, tmp_path, capsys):
    out = tmp_path / "run"
    main(train_args(demo_path, out))
    capsys.readouterr()
    longer = train_args(demo_path, out, "--resume")
    longer[longer.index("--steps") + 1] = "60"
    main(longer)
    printed = capsys.readouterr()
    assert "already finished" not in printed.err and "| last-3 return |" in printed.out
    assert json.loads((out / "config.json").read_text())["config"]["steps"] == 60
    shorter = train_args(demo_path, out, "--resume")
    shorter[shorter.index("--steps") + 1] = "20"
    with pytest.raises(SystemExit) as exc:
        main(shorter)
    assert exc.value.code == 2 and "--steps 20 would shorten it" in capsys.readouterr().err
    main(longer)  # once more: finished at 60, nothing to train
    assert "already finished at step 60" in capsys.readouterr().err


def test_version_prints_the_version_without_importing_jax(capsys):
    main(["--version"])
    assert capsys.readouterr().out == f"poil {poil.__version__}\n"
    code = "import sys, poil.cli\npoil.cli.main(['--version'])\nprint('jax' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.splitlines() == [f"poil {poil.__version__}", "False"]
    run = subprocess.run(
        [sys.executable, "-m", "poil.cli", "--version"], capture_output=True, text=True
    )
    assert run.returncode == 0 and run.stdout.startswith("poil ")
