"""Every code block of README.md and docs/*.md runs here, so that a renamed parameter or flag
cannot leave a broken example behind.

``REGISTRY`` classifies each ```bash / ```python block, keyed by its file and a part of its
first line that is not a comment: how it runs, or why (a part of) it does not. A block the
registry does not classify fails, and so does an entry that names no block.

- A bash block runs with ``bash -e`` in a directory of its own, where its setup has made the
  inputs the block names, under the names the block gives them (``PATH/TO/hopper.npz``,
  ``EXPERTS_DIR``, ``RUN_DIR`` are real files and folders there), with the venv's ``poil`` on
  PATH and ``MINARI_DATASETS_PATH`` inside that directory. Optional parts (``[--workers 2]``)
  are written out, or left out where the entry says so. What an entry changes is declared in
  it and printed: ``replace`` (text substitutions, e.g. fewer steps), ``append`` (flags added
  to each command that starts with a given prefix), ``parse`` (commands only parsed by
  ``poil``'s own parser, nothing run, with the reason) and ``skip`` (commands not run, with
  the reason). Blocks with the same ``shared`` name run in one directory, where a command one of
  them ran is not run again (the committed stores, read by many blocks alike); ``after`` names
  the registry key of a block of the same directory that makes this one's inputs, run first.
- A Python block runs as written (``exec`` in its directory) after its setup, but for a
  declared ``replace`` (fewer steps). README's runs in tests/end_to_end/test_readme.py (on
  pendulum, door and Hopper runs) and docs/python.md's in tests/api/test_python_doc.py, which
  find them by their markers (``RunBy``).

``test_the_summary`` prints what runs with which substitutions, which blocks and commands do
not run here and why, and how many blocks run (``pytest -s``).
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import shlex
import shutil
import subprocess
import sys
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from poil import embedded
from tests import ROOT
from tests.doc_blocks import Block, commands, documented_blocks, resolve_optional

pytestmark = pytest.mark.slow

BLOCKS = documented_blocks(ROOT)
CODE = [b for b in BLOCKS if b.kind]
REGISTRY_FILE = "tests/end_to_end/test_documented_examples.py"

Setup = Callable[[Path], None]


# What the blocks read, made where they read it --------------------------------------------


def hopper_expert(*paths: str) -> Setup:
    """The embedded Hopper expert (a TD3 actor, poil-policy/1) at each of ``paths``."""

    def setup(place: Path) -> None:
        for path in paths:
            (place / path).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(embedded.expert_path("hopper"), place / path)

    setup.__doc__ = f"the embedded Hopper expert at {', '.join(paths)}"
    return setup


def folders(*paths: str) -> Setup:
    """Empty folders the block names (a data root, an experts folder no dataset is collected
    from)."""

    def setup(place: Path) -> None:
        for path in paths:
            (place / path).mkdir(parents=True, exist_ok=True)

    setup.__doc__ = f"empty folders {', '.join(paths)}"
    return setup


def hopper_run(out: str) -> Setup:
    """A run of seconds at ``out``: POIL on 64 random-action Hopper steps, 20 updates, seeds 0
    and 1, one hidden layer of 8 (its episodes are short, so filming them is quick)."""

    def setup(place: Path) -> None:
        from poil.data.loaders import save_npz
        from poil.training.run import train
        from tests.pendulum import tiny_config
        from tests.random_demos import random_demonstrations

        demo = place / "hopper-random.npz"
        if not demo.exists():
            save_npz(random_demonstrations("hopper", 64), demo)
        cfg = tiny_config(str(demo), task="hopper", steps=20, chunk=20, eval_every=20, hidden=(8,))
        train(cfg, place / out, progress=False)

    setup.__doc__ = f"a 20-update Hopper POIL run (seeds 0, 1) at {out}"
    return setup


def hopper_dataset(dataset_id: str, episodes: int = 3) -> Setup:
    """Minari dataset ``dataset_id`` in the block's data root: the embedded expert's
    deterministic Hopper episodes, as ``poil collect --actions mean`` writes them."""

    def setup(place: Path) -> None:
        from poil.data.collect import collect

        collect(
            embedded.expert_path("hopper"),
            "hopper",
            episodes=episodes,
            actions="mean",
            seed=0,
            dataset_id=dataset_id,
            root=str(place / "minari"),
            progress=False,
        )

    setup.__doc__ = f"{episodes} expert Hopper episodes as Minari dataset {dataset_id}"
    return setup


def door_dataset(dataset_id: str, episodes: int = 5, steps: int = 10) -> Setup:
    """Minari dataset ``dataset_id`` in the block's data root: ``episodes`` door episodes of
    ``steps`` random actions, written by Minari's own collector."""

    def setup(place: Path) -> None:
        import warnings

        import gymnasium as gym
        import minari

        from poil.envs.tasks import get_task

        get_task("door")  # registers the Adroit environments
        before = os.environ.get("MINARI_DATASETS_PATH")
        os.environ["MINARI_DATASETS_PATH"] = str(place / "minari")  # where minari writes
        try:
            env = minari.DataCollector(gym.make("AdroitHandDoor-v1"))
            env.action_space.seed(0)
            for e in range(episodes):
                env.reset(seed=e)
                for _ in range(steps):
                    env.step(env.action_space.sample())
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                env.create_dataset(dataset_id, algorithm_name="random")
            env.close()
        finally:
            if before is None:
                os.environ.pop("MINARI_DATASETS_PATH")
            else:
                os.environ["MINARI_DATASETS_PATH"] = before

    setup.__doc__ = f"{episodes} random door episodes of {steps} steps as {dataset_id}"
    return setup


def pen_expert(path: str) -> Setup:
    """A random tanh actor of pen's dimensions at ``path`` (poil-policy/1, as `poil expert
    export` writes one)."""

    def setup(place: Path) -> None:
        import jax

        from poil.expert.config import ExpertConfig
        from poil.expert.export import export_actor
        from poil.nets.policy import PolicySpec, init_policy

        spec = PolicySpec(45, 24, hidden=(8,), head="tanh")
        (place / path).parent.mkdir(parents=True, exist_ok=True)
        cfg = ExpertConfig(task="pen", hidden=spec.hidden)
        export_actor(cfg, spec, init_policy(jax.random.PRNGKey(0), spec), place / path)

    setup.__doc__ = f"a random pen actor at {path}"
    return setup


def repository_files(*paths: str) -> Setup:
    """Copies of the repository's ``paths`` (the committed results stores, a script, a
    document a command rewrites), so that what the block writes lands in the copies; a folder
    of scripts the block only reads (``analysis``) is linked."""

    def setup(place: Path) -> None:
        for path in paths:
            source, target = ROOT / path, place / path
            target.parent.mkdir(parents=True, exist_ok=True)
            if path == "analysis":
                target.symlink_to(source)
            elif source.is_dir():
                shutil.copytree(source, target)
            else:
                shutil.copy2(source, target)

    setup.__doc__ = f"copies of the repository's {', '.join(paths)}"
    return setup


STORES = repository_files("results", "docs/REPORT.md", "scripts/reproduce_paper.sh")
"""The committed stores (complete: `poil reproduce` of one trains nothing, only rebuilds it),
the report `--refresh` rewrites, and the queue script (it runs from its own folder's parent)."""


# Checks a block's outcome gets -------------------------------------------------------------


def extras_exist(block: Block) -> None:
    """Every extra a pip line of the block names (``".[video]"``, ``"poil[s3]"``) is one of
    pyproject.toml's optional dependencies."""
    declared = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    named = re.findall(r"(?:\.|poil)\[([\w,-]+)\]", block.text)
    assert named, f"{block.where}: no extra named"
    for extra in ",".join(named).split(","):
        assert extra in declared["optional-dependencies"], (
            f"{block.where}: extra {extra!r} is not in pyproject.toml"
        )


# The registry ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Bash:
    """Run the block with ``bash -e`` after ``setup``; see the module's docstring for the
    rest. Every key of ``replace``, ``append``, ``parse`` and ``skip`` must match."""

    setup: tuple[Setup, ...] = ()
    replace: dict[str, str] = field(default_factory=dict)
    append: dict[str, str] = field(default_factory=dict)
    parse: dict[str, str] = field(default_factory=dict)
    skip: dict[str, str] = field(default_factory=dict)
    env: dict[str, str] = field(default_factory=dict)
    keep_optional: bool = True
    shared: str | None = None
    after: tuple[str, str] | None = None
    makes: tuple[str, ...] = ()
    check: Callable[[Block], None] | None = None


@dataclass(frozen=True)
class Python:
    """Run the block (``exec`` in its directory) after ``setup``, as written but for
    ``replace`` (printed); its output holds ``prints`` where given. ``xfail``: the reason it
    is known to fail, raising ``raises`` (strict: a block that runs, or fails otherwise, fails
    the test)."""

    setup: tuple[Setup, ...] = ()
    replace: dict[str, str] = field(default_factory=dict)
    prints: str | None = None
    xfail: str | None = None
    raises: type[BaseException] | None = None


@dataclass(frozen=True)
class RunBy:
    """Run as written by another test file, which reads the block's file (and finds the block
    by ``marker``, the comment above it, where given); this test checks that they are there."""

    test: str
    marker: str | None = None


STEPS = {"--steps 100000": "--steps 40"}
"""The paper's 100k updates, run as 40 here."""
FULL_QUEUE = (
    "the whole queue: every experiment's `poil reproduce` in turn (core-hours on a fresh store, "
    "minutes on the complete committed ones); its --status form runs"
)
HOPPER_DATA = {"MINARI_DATASETS_PATH": "{place}/DIR"}
"""The data root of README's first block (its `[--data-root DIR]`), for the blocks after it."""
USAGE_COLLECT = ("docs/usage.md", "poil collect --expert PATH/TO/hopper.npz")
NO_CLUSTER = "needs a Ray cluster of other hosts (and S3 storage); tests/end_to_end/test_cluster.py"

REGISTRY: dict[tuple[str, str], Bash | Python | RunBy] = {
    ("README.md", "make demo"): Bash(
        replace={
            "make demo ": 'make -n -C "$POIL_REPO" demo ',
            "make test ": 'make -n -C "$POIL_REPO" test ',
        },
        skip={
            "make test-newer": "finds or builds a CPython 3.13 (scripts/newer_python.sh) in a "
            "recursive make, which `make -n` still runs; the demo and the suite are dry runs",
        },
    ),
    ("README.md", "python3 -m venv .venv"): Bash(
        skip={"pip install": "pip install from an index (the extras it names are checked)"},
        check=extras_exist,
    ),
    ("README.md", "poil collect --expert PATH/TO/hopper.npz"): Bash(
        setup=(hopper_expert("PATH/TO/hopper.npz"), folders("DIR")),
        replace=STEPS,
        env=HOPPER_DATA,
        shared="hopper",
        parse={
            "--video videos/": "films 3 Hopper members in software rendering (minutes); the "
            "same command runs in docs/usage.md's block on a run of short episodes"
        },
        makes=("DIR/poil/hopper/expert-v0", "runs/hopper-poil/summary.json"),
    ),
    ("README.md", "import gymnasium as gym"): RunBy(
        test="tests/end_to_end/test_readme.py", marker="<!-- README example"
    ),
    ("README.md", "poil reproduce table1 --scale full"): Bash(
        setup=(STORES, folders("EXPERTS_DIR")),
        skip={"scripts/reproduce_paper.sh": FULL_QUEUE},
        parse={
            "--deadline 2h30m": "on a complete committed store it starts no group (what "
            "--deadline decides) and only rebuilds the store, as the line above does"
        },
        shared="stores",
    ),
    USAGE_COLLECT: Bash(
        setup=(hopper_expert("PATH/TO/hopper.npz"), folders("DIR")),
        env=HOPPER_DATA,
        shared="hopper",
        makes=("DIR/poil/hopper/expert-v0",),
    ),
    ("docs/usage.md", "poil train poil --task hopper"): Bash(
        replace=STEPS,
        env=HOPPER_DATA,
        shared="hopper",
        after=USAGE_COLLECT,
        makes=("runs/hopper-poil/summary.json", "runs/hopper-bc/summary.json"),
    ),
    ("docs/usage.md", "poil train poil --help"): Bash(
        env=HOPPER_DATA,
        shared="hopper",
        after=USAGE_COLLECT,
        append={
            "poil train poil --task": "--steps 40",
            "poil train mcnn": "--steps 40",
            "poil train odice": "--steps 40",
        },
    ),
    ("docs/usage.md", "import poil"): Python(
        setup=(hopper_dataset("poil/hopper/expert-v0"),),
        replace={'out="runs/hopper-poil",': 'out="runs/hopper-poil", steps=40,'},
        prints="bc_weight",
    ),
    ("docs/usage.md", "D=poil-reproduce/door/door-sample-5000ep-s0-v0"): Bash(
        setup=(door_dataset("poil-reproduce/door/door-sample-5000ep-s0-v0"),),
        replace={"--demos 5000": "--demos 5"},
        append={"poil train": "--steps 40 --eval-episodes 2"},
    ),
    ("docs/usage.md", "poil eval --run runs/hopper-poil --episodes 20"): Bash(
        setup=(hopper_run("runs/hopper-poil"),),
        makes=("videos",),
    ),
    ("docs/usage.md", "import gymnasium as gym"): Python(
        setup=(hopper_run("runs/hopper-poil"),), prints="Policy(poil on hopper, --hidden 8,"
    ),
    ("docs/python.md", "import poil"): RunBy(
        "tests/api/test_python_doc.py", marker="<!-- run verbatim by tests/api/test_python_doc.py"
    ),
    ("docs/python.md", "poil compare runs/hopper-poil runs/hopper-bc"): RunBy(
        "tests/api/test_python_doc.py"
    ),
    ("docs/usage.md", "poil export runs/hopper-poil"): Bash(
        setup=(hopper_run("runs/hopper-poil"),),
        makes=("hopper-poil.npz", "videos", "minari/mine/hopper-v0"),
    ),
    ("docs/usage.md", "python3.13 -m venv .venv"): Bash(
        skip={"pip install": "pip install from an index, for a GPU (its extras are checked)"},
        check=extras_exist,
    ),
    ("docs/cluster.md", 'pip install "poil[s3]"'): Bash(
        skip={"pip install": "pip install from an index (its extra is checked)"},
        parse={"poil reproduce": NO_CLUSTER, "poil status": "reads S3 storage (s3://BUCKET)"},
        check=extras_exist,
    ),
    ("docs/cluster.md", "ray start --head"): Bash(
        skip={
            "ray start": "starts Ray nodes that block (the cluster test starts them itself)",
            "unshare --mount": "the second Ray node, blocking, in a mount namespace of its own "
            "(test_cluster.py starts one)",
        },
        parse={"poil reproduce": "needs the two-node cluster above; test_cluster.py runs it"},
    ),
    ("docs/experts.md", "poil expert train --task hopper"): Bash(
        replace={"--steps 1000000": "--steps 300 --start-steps 100 --eval-every 300"},
        append={"poil collect": "--no-progress"},
        makes=("runs/expert-hopper/best_actor.npz", "hopper-expert.npz", "hopper-demos.npz"),
    ),
    ("docs/reproducing.md", "poil reproduce table1 --scale smoke|reduced|full"): Bash(
        setup=(STORES, folders("EXPERTS_DIR")),
        replace={"smoke|reduced|full": "full"},
        shared="stores",
    ),
    ("docs/reproducing.md", "poil reproduce readings --scale reduced --check GROUP_ID"): Bash(
        keep_optional=False,
        parse={"--check GROUP_ID": "reruns a stored 20k-step, 3-seed group (core-minutes)"},
    ),
    ("docs/reproducing.md", "poil status table1:full table2:reduced --brief"): Bash(
        setup=(STORES,), shared="stores"
    ),
    ("docs/reproducing.md", 'poil compare "table1_reading_h1:full:POIL λ=0 · H1"'): Bash(
        setup=(STORES,),
        shared="stores",
        makes=("results/report/table1_h1_against_baselines.png",),
    ),
    ("docs/reproducing.md", "EXPERTS=EXPERTS_DIR scripts/reproduce_paper.sh"): Bash(
        setup=(STORES,),
        skip={"EXPERTS=EXPERTS_DIR scripts/reproduce_paper.sh": FULL_QUEUE},
        shared="stores",
    ),
    ("docs/REPORT.md", "EXPERTS=EXPERTS_DIR scripts/reproduce_paper.sh"): Bash(
        setup=(
            STORES,
            repository_files("analysis"),
            hopper_expert("EXPERTS_DIR/mujoco/hopper.npz", "EXPERT_NPZ"),
            pen_expert("EXPERTS_DIR/adroit/pen.npz"),
            hopper_run("RUN_DIR"),
        ),
        replace={
            "DATASET --demos 100 5000": "embedded:hopper --demos 3 10",
            "--episodes 100": "--episodes 2",
        },
        skip={
            "EXPERTS=EXPERTS_DIR scripts/reproduce_paper.sh": FULL_QUEUE,
            'DEADLINE="now + 150 minutes"': FULL_QUEUE,
        },
        shared="stores",
    ),
    ("docs/REPORT.md", "poil collect --expert EXPERTS_DIR/mujoco/hopper.npz"): Bash(
        setup=(hopper_expert("EXPERTS_DIR/mujoco/hopper.npz"), folders("DATA_ROOT")),
        replace=STEPS,
        makes=("runs/hopper_poil_gauss/summary.json", "runs/hopper_bc_gauss/summary.json"),
    ),
}


# Reading the registry ----------------------------------------------------------------------


def entry_for(block: Block) -> tuple[tuple[str, str], Bash | Python | RunBy] | None:
    found = [(k, e) for k, e in REGISTRY.items() if k[0] == block.file and k[1] in block.head]
    assert len(found) <= 1, f"{block.where}: registry keys {[k for k, _ in found]} all match it"
    return found[0] if found else None


def unclassified(block: Block) -> str:
    return (
        f"{block.where}: a ```{block.lang} block the registry does not classify (its first "
        f"line: {block.head!r}). Add an entry to REGISTRY in {REGISTRY_FILE}, keyed "
        f"({block.file!r}, <a part of that line that no other block of the file has>): Bash(...) "
        "or Python(...) with what it needs to run here, or Bash(skip={...}) / Bash(parse={...}) "
        "with the reason a command cannot run here."
    )


@dataclass(frozen=True)
class Command:
    """One command of a bash block as it runs here: ``how`` is "run", "parse" or "skip"."""

    text: str
    how: str
    reason: str = ""


def plan(block: Block, entry: Bash) -> list[Command]:
    """The block's commands after the entry's substitutions, each with how it is run."""
    text = block.text
    for old, new in entry.replace.items():
        assert old in text, f"{block.where}: replace key {old!r} is not in the block (stale)"
        text = text.replace(old, new)
    used: set[str] = set()
    out = []
    for raw in commands(text):
        line = resolve_optional(raw, entry.keep_optional)
        for prefix, flags in entry.append.items():
            if line.startswith(prefix):
                used.add(prefix)
                code, comment = split_comment(line)
                line = f"{code.rstrip()} {flags}{comment}"
        how, reason = "run", ""
        keys = [k for k in [*entry.skip, *entry.parse] if k in line]
        if keys:  # the key found first in the line decides (then the longest)
            key = min(keys, key=lambda k: (line.index(k), -len(k)))
            used.add(key)
            how = "skip" if key in entry.skip else "parse"
            reason = entry.skip.get(key) or entry.parse[key]
        out.append(Command(line, how, reason))
    for key in [*entry.append, *entry.skip, *entry.parse]:
        assert key in used, f"{block.where}: registry key {key!r} matches no command (stale)"
    return out


def same(command: str) -> str:
    """What two commands that do the same have in common: the words, without the comment."""
    return " ".join(shlex.split(command, comments=True))


def split_comment(line: str) -> tuple[str, str]:
    """A command line's code and its trailing comment (``#`` after blank space)."""
    match = re.search(r"\s#", line)
    return (line, "") if match is None else (line[: match.start()], line[match.start() :])


def parse_only(block: Block, command: str) -> None:
    """``poil``'s own parser reads ``command`` (nothing is run): a flag or a value it no longer
    takes fails here."""
    from poil.cli import _parse

    argv = shlex.split(command, comments=True)
    assert argv[0] == "poil", f"{block.where}: only poil commands can be parsed: {command}"
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err):
            args = _parse(argv[1:])
            if hasattr(args, "config"):
                args.config()
    except SystemExit as e:
        pytest.fail(f"{block.where}: `{command}` does not parse: {err.getvalue().strip()} ({e})")


# The tests ---------------------------------------------------------------------------------


def _param(block: Block):
    found = entry_for(block)
    entry = found[1] if found else None
    marks = ()
    if isinstance(entry, Python) and entry.xfail:
        marks = pytest.mark.xfail(strict=True, reason=entry.xfail, raises=entry.raises)
    return pytest.param(block, id=block.where, marks=marks)


@pytest.mark.parametrize("block", [_param(b) for b in CODE])
def test_the_documented_block_runs(
    block: Block, tmp_path: Path, tmp_path_factory: pytest.TempPathFactory, monkeypatch
) -> None:
    found = entry_for(block)
    if found is None:
        pytest.fail(unclassified(block))
    _, entry = found
    if isinstance(entry, RunBy):
        run_by(block, entry)
    elif isinstance(entry, Python):
        run_python(block, entry, tmp_path, monkeypatch)
    else:
        place = block_place(entry, tmp_path, tmp_path_factory)
        if entry.after is not None:
            first = REGISTRY[entry.after]
            assert isinstance(first, Bash) and first.shared == entry.shared, entry.after
            (before,) = [b for b in CODE if b.file == entry.after[0] and entry.after[1] in b.head]
            run_bash(before, first, block_place(first, tmp_path, tmp_path_factory))
        run_bash(block, entry, place)


def run_by(block: Block, entry: RunBy) -> None:
    test = ROOT / entry.test
    assert test.is_file(), f"{block.where}: {entry.test} is gone"
    assert Path(block.file).name in test.read_text(), f"{entry.test} reads no {block.file}"
    if entry.marker is not None:
        lines = (ROOT / block.file).read_text().splitlines()
        above = lines[block.line - 2] if block.line >= 2 else ""
        assert entry.marker in above, (
            f"{block.where}: the line above the block should be the marker {entry.test} finds "
            f"it by ({entry.marker!r})"
        )
    print(f"\n{block.where}: run by {entry.test}")


def run_python(block: Block, entry: Python, place: Path, monkeypatch) -> None:
    for setup in entry.setup:
        setup(place)
    monkeypatch.chdir(place)
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(place / "minari"))
    print(f"\n{block.where}: python, in {place}")
    text = block.text
    for old, new in entry.replace.items():
        assert old in text, f"{block.where}: replace key {old!r} is not in the block (stale)"
        text = text.replace(old, new)
        print(f"  replace {old!r} -> {new!r}")
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(text, block.where, "exec"), {"__name__": "__main__"})
    print(out.getvalue())
    if entry.prints is not None:
        assert entry.prints in out.getvalue(), (block.where, out.getvalue())


ENV = {"POIL_CPU_DEVICES": "1"}
"""Set for every bash block: one JAX CPU device per process (docs/usage.md, "Training"), so
that a run compiles its program once, not once per device's share of the members."""

_SHARED: dict[str, Path] = {}
"""The directory of each ``Bash.shared`` name in this process."""
_SET_UP: dict[Path, set[str]] = {}
"""The setups done in each directory, by their docstrings."""
_RAN: dict[tuple[Path, str, str], str] = {}
"""(shared directory, the entry's env, command) -> the block that ran it there."""


def block_place(entry: Bash, tmp_path: Path, factory: pytest.TempPathFactory) -> Path:
    """The block's directory, its setups done (once per shared directory)."""
    if entry.shared is None:
        place = tmp_path / "block"
        place.mkdir()
    else:
        if entry.shared not in _SHARED:
            _SHARED[entry.shared] = factory.mktemp(entry.shared)
        place = _SHARED[entry.shared]
    done = _SET_UP.setdefault(place, set())
    for setup in entry.setup:
        if setup.__doc__ not in done:
            setup(place)
            done.add(setup.__doc__)
    (place / "minari").mkdir(exist_ok=True)
    return place


def run_bash(block: Block, entry: Bash, place: Path) -> None:
    planned = plan(block, entry)
    if entry.check is not None:
        entry.check(block)
    env = {
        **os.environ,
        "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
        "MINARI_DATASETS_PATH": str(place / "minari"),
        "POIL_REPO": str(ROOT),
        **ENV,
    }
    env.pop("POIL_EXPERTS", None)
    env.update({k: v.format(place=place) for k, v in entry.env.items()})
    script, runs = ["PS4='+ [${SECONDS}s] '; set -x"], []
    for c in planned:
        ran = _RAN.get((place, str(entry.env), same(c.text))) if entry.shared else None
        if c.how == "run" and ran is None:
            script.append(c.text)
            runs.append(same(c.text))
        elif c.how == "run":
            script.append(f": RAN {shlex.quote(c.text)}  # in this directory, for {ran}")
        else:
            if c.how == "parse":
                parse_only(block, c.text)
            script.append(f": {c.how.upper()} {shlex.quote(c.text)}  # {c.reason}")
    print(f"\n{block.where}: bash -e, in {place}")
    for what, changes in (("replace", entry.replace), ("append", entry.append)):
        for old, new in changes.items():
            print(f"  {what} {old!r} -> {new!r}")
    for k, v in {**ENV, **entry.env}.items():
        print(f"  env {k}={v}")
    print("\n".join(script[1:]))
    (place / "block.sh").write_text("\n".join(script) + "\n")
    if runs:
        done = subprocess.run(
            ["bash", "-e", "block.sh"],
            cwd=place,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            timeout=600,
        )
        trace = [line for line in done.stdout.splitlines() if line.startswith("+ [")]
        print("what ran, at seconds since the block started:", *trace, sep="\n  ")
        assert done.returncode == 0, (
            f"{block.where}: the block failed (exit {done.returncode}):\n"
            + "\n".join(script[1:])
            + f"\n--- its output, last 6000 characters:\n{done.stdout[-6000:]}"
        )
        _RAN.update({(place, str(entry.env), text): block.where for text in runs})
    for path in entry.makes:
        assert (place / path).exists(), f"{block.where}: made no {path}"


def test_every_registry_entry_names_a_block() -> None:
    stale = [
        key for key in REGISTRY if not any(b.file == key[0] and key[1] in b.head for b in CODE)
    ]
    assert not stale, (
        f"REGISTRY entries in {REGISTRY_FILE} that match no block's first line (the block "
        f"changed or went: update or remove them): {stale}"
    )


def test_an_unlabelled_block_is_no_command() -> None:
    """An unlabelled block is output or a layout; one that starts like a command is code
    someone forgot to label (and so to run here)."""
    starts = ("poil ", "python ", "python3 ", "make ", "pip ", "import ", "from ")
    unlabelled = [b for b in BLOCKS if not b.kind and b.head.startswith(starts)]
    assert not unlabelled, [
        f"{b.where}: starts like code ({b.head!r}): label it ```bash or ```python"
        for b in unlabelled
    ]


def test_the_summary() -> None:
    """What runs with which substitutions, which blocks and commands do not run here and why,
    and N of M blocks run; fails while a block is unclassified."""
    changed, not_run, missing = [], [], []
    ran = part = elsewhere = 0
    for block in CODE:
        found = entry_for(block)
        if found is None:
            missing.append(f"  {block.where}: unclassified ({block.head!r})")
            continue
        entry = found[1]
        if isinstance(entry, RunBy):
            ran, elsewhere = ran + 1, elsewhere + 1
            changed.append(f"  {block.where}: run by {entry.test}")
        elif isinstance(entry, Python) and entry.xfail:
            not_run.append(f"  {block.where}: python, fails as it stands: {entry.xfail}")
        elif isinstance(entry, Python):
            ran += 1
            if entry.replace:
                edits = [f"replace {a!r} -> {b!r}" for a, b in entry.replace.items()]
                changed.append(f"  {block.where}: " + "; ".join(edits))
        else:
            planned = plan(block, entry)
            skipped = [c for c in planned if c.how != "run"]
            if len(skipped) < len(planned):
                ran, part = ran + 1, part + bool(skipped)
            if skipped:
                done = "in part" if len(skipped) < len(planned) else "no command runs"
                not_run.append(f"  {block.where} ({done}):")
                not_run += [f"    {c.how} `{c.text}`: {c.reason}" for c in skipped]
            edits = [f"replace {a!r} -> {b!r}" for a, b in entry.replace.items()]
            edits += [f"append {b!r} to `{a} ...`" for a, b in entry.append.items()]
            edits += [f"env {k}={v}" for k, v in entry.env.items()]
            edits += [] if entry.keep_optional else ["[optional parts] left out"]
            if edits:
                changed.append(f"  {block.where}: " + "; ".join(edits))
    print(f"\nEvery bash block runs with {' '.join(f'{k}={v}' for k, v in ENV.items())}.")
    print("Blocks run with substitutions, or elsewhere:", *changed, sep="\n")
    print(
        "Blocks not run here, or not in full (parse: poil's parser reads it):", *not_run, sep="\n"
    )
    if missing:
        print("Blocks the registry does not classify:", *missing, sep="\n")
    print(f"{ran} of {len(CODE)} blocks run ({part} of them in part, {elsewhere} by another test)")
    assert not missing, f"{len(missing)} blocks unclassified: see the output above"


def test_the_reading_of_blocks_commands_and_optional_parts() -> None:
    from tests.doc_blocks import fenced_blocks

    text = (
        "x\n```bash\n# a comment\npoil a \\\n    --b 1 [--c DIR]  # why\n\n```\n  ~~~\n  y\n  ~~~\n"
    )
    bash, other = fenced_blocks(text, "f.md")
    assert (bash.where, bash.kind, bash.head) == ("f.md:2", "bash", "poil a \\")
    assert (other.line, other.kind, other.text) == (8, None, "y\n")
    (command,) = commands(bash.text)
    assert command == "poil a --b 1 [--c DIR]  # why"
    assert resolve_optional(command, keep=True) == "poil a --b 1 --c DIR  # why"
    assert resolve_optional(command, keep=False) == "poil a --b 1   # why"


def test_a_flag_poil_no_longer_takes_fails_the_parse() -> None:
    block = Block("f.md", 1, "bash", "")
    parse_only(block, "poil train poil --task hopper --bc-weight 0 1")
    with pytest.raises(pytest.fail.Exception, match="does not parse"):
        parse_only(block, "poil train poil --task hopper --bc-weigth 0 1")
