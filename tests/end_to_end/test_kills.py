"""Real kills (SIGKILL) at seeded random moments of `poil train`, `poil collect` and
`poil reproduce`: rerunning the same command after each gives the uninterrupted result, and the
results store has no lost or duplicated row (issue "Guard rails", 5)."""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tests import TESTS
from tests.expert_files import berkeley_arrays, hopper_experts, write
from tests.pendulum import train_args

POIL = [sys.executable, "-m", "poil.cli"]


def newest(root: Path, pattern: str = "checkpoint.npz") -> int:
    """The newest modification time (ns) of a file named ``pattern`` under ``root`` (a
    checkpoint, by default); 0 while there is none."""
    times = [0]
    try:
        paths = list(root.rglob(pattern))
    except FileNotFoundError:  # a folder removed while it was listed (a start clearing it)
        return 0
    for path in paths:
        with contextlib.suppress(FileNotFoundError):  # replaced between listing and stat
            times.append(path.stat().st_mtime_ns)
    return max(times)


@dataclass
class Kills:
    made: int = 0
    """Starts killed before they finished."""
    mid_run: int = 0
    """Of those, the ones killed after writing a checkpoint (not in start-up)."""


def kill_and_finish(
    cmd: list[str],
    rng: np.random.Generator,
    kills: int,
    span: tuple,
    watch: Path | None = None,
    pattern: str = "checkpoint.npz",
) -> Kills:
    """Start ``cmd`` again and again, each time killing it after a random delay in ``span``
    seconds, until ``kills`` kills were made (a start that finishes before its kill counts
    none); then once more to the end.

    With ``watch`` (a folder the command checkpoints into: files named ``pattern``), three starts
    in four (drawn from ``rng``) are instead killed within a random 0.1 s after their first new
    checkpoint, however
    long start-up takes on this machine (up to a minute): those kills land mid-run. The rest
    keep the delay, which mostly lands in start-up, or the same 0.1 s after a first checkpoint
    if that comes sooner. Each start then makes little progress, so the run cannot finish before
    its ``kills`` kills, however fast the machine."""
    out = Kills()
    for _ in range(4 * kills):
        if out.made == kills:
            break
        delay, after = float(rng.uniform(*span)), float(rng.uniform(0.0, 0.1))
        mid_run = watch is not None and bool(rng.random() < 0.75)
        before = 0 if watch is None else newest(watch, pattern)
        proc = subprocess.Popen(
            cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=TESTS
        )
        kill_at = time.monotonic() + (60.0 if mid_run else delay)
        progressed = False
        while proc.poll() is None and time.monotonic() < kill_at:
            # Newer, not merely other: a start may first delete what the last one left.
            if watch is not None and not progressed and newest(watch, pattern) > before:
                progressed = True
                kill_at = min(kill_at, time.monotonic() + after)  # delayed starts too
            time.sleep(0.01)
        if proc.poll() is None:
            proc.kill()
            proc.wait()
            out.made += 1
            out.mid_run += progressed
    subprocess.run(cmd, check=True, capture_output=True, cwd=TESTS)
    return out


def test_train_killed_eight_times_resumes_to_the_uninterrupted_run(demo_path, tmp_path):
    def args(out):
        a = train_args(demo_path, out, "--resume")
        a[a.index("--steps") + 1] = "800"
        return a

    subprocess.run([*POIL, *args(tmp_path / "full")], check=True, capture_output=True)
    kills = kill_and_finish(
        [*POIL, *args(tmp_path / "cut")],
        np.random.default_rng(8),
        8,
        (1.5, 6.0),
        watch=tmp_path / "cut",
    )
    assert kills.made == 8 and kills.mid_run >= 6  # rng 8 draws 6 mid-run starts of 8
    for name in ("eval.csv", "metrics.jsonl", "summary.json"):
        full, cut = (tmp_path / d / name for d in ("full", "cut"))
        if name == "summary.json":  # provenance (timestamps aside) and numbers
            a, b = json.loads(full.read_text()), json.loads(cut.read_text())
            assert a["members"] == b["members"] and a["groups"] == b["groups"]
        else:
            assert full.read_text() == cut.read_text()


def test_collect_killed_six_times_gives_the_uninterrupted_dataset(tmp_path):
    import minari

    expert = write(tmp_path / "hopper.npz", berkeley_arrays())

    def cmd(root):
        return [
            *POIL,
            "collect",
            "--expert",
            expert,
            "--task",
            "hopper",
            "--episodes",
            "400",
            "--actions",
            "sample",
            "--seed",
            "4",
            "--out",
            "test/k-v0",
            "--root",
            str(root),
        ]

    subprocess.run(cmd(tmp_path / "full"), check=True, capture_output=True)
    # Some kills land after episodes reached the dataset's file (the first flush), so that the
    # next start has a half-written dataset to clear.
    kills = kill_and_finish(
        cmd(tmp_path / "cut"),
        np.random.default_rng(6),
        6,
        (1.0, 5.0),
        watch=tmp_path / "cut",
        pattern="*.hdf5",
    )
    assert kills.made == 6 and kills.mid_run >= 2, kills
    one, two = (
        minari.MinariDataset(tmp_path / d / "test" / "k-v0" / "data") for d in ("full", "cut")
    )
    assert one.total_episodes == two.total_episodes == 400
    for a, b in zip(one.iterate_episodes(), two.iterate_episodes(), strict=True):
        for name in ("observations", "actions", "rewards", "terminations", "truncations"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        for key in a.infos:
            np.testing.assert_array_equal(a.infos[key], b.infos[key])


def test_reproduce_killed_six_times_keeps_every_row_once(tmp_path):
    experts = hopper_experts(tmp_path)

    def cmd(name):
        run = tmp_path / name
        return [
            sys.executable,
            str(TESTS / "kill_target.py"),
            "--experts",
            str(experts),
            "--work",
            str(run / "work"),
            "--results",
            str(run / "results"),
            "--data-root",
            str(tmp_path / "minari"),
        ]

    subprocess.run(cmd("full"), check=True, capture_output=True, cwd=TESTS)
    kills = kill_and_finish(cmd("cut"), np.random.default_rng(7), 6, (1.5, 7.0), tmp_path / "cut")
    assert kills.made == 6 and kills.mid_run >= 2  # rng 7 draws 2 mid-run starts of 6

    def rows(name):
        with open(tmp_path / name / "results" / "tiny" / "smoke" / "results.csv") as f:
            import csv

            return [
                (r["method"], r["seed"], r["step"], r["metric"], r["value"])
                for r in csv.DictReader(f)
            ]

    full, cut = rows("full"), rows("cut")
    assert len(cut) == len(set(cut)) and sorted(cut) == sorted(full)
