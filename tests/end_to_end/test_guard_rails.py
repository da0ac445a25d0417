"""Bad arguments and files are refused before any work, with one line naming the field; what
was finished is not lost (issue "Guard rails")."""

from __future__ import annotations

import json
import os
import shutil
import stat

import numpy as np
import pytest

from poil.cli import main
from poil.data.loaders import save_npz
from tests.pendulum import controller_demonstrations, train_args


def run_cli(args, capsys) -> tuple[int, str]:
    try:
        main(args)
    except SystemExit as e:
        return int(e.code or 0), capsys.readouterr().err
    return 0, capsys.readouterr().err


def with_flag(args: list[str], name: str, *values: str) -> list[str]:
    """``args`` with ``name`` set to ``values`` (replacing its values if present)."""
    args = list(args)
    if name in args:
        i = args.index(name)
        j = i + 1
        while j < len(args) and not args[j].startswith("--"):
            j += 1
        args[i + 1 : j] = list(values)
    else:
        args += [name, *values]
    return args


@pytest.mark.parametrize(
    "name, values, message",
    [
        ("--bc-weight", ("nan",), "--bc-weight: expected a finite number >= 0, got nan"),
        ("--lam", ("1",), "(--lam is --bc-weight here)"),
        ("--beta", ("-1",), "--beta: expected a finite number > 0, got -1.0"),
        ("--lr", ("-1",), "--lr: expected a finite number > 0, got -1.0"),
        ("--batch-size", ("0",), "--batch-size: expected an integer >= 1, got 0"),
        ("--steps", ("0",), "--steps: expected an integer >= 1, got 0"),
        ("--steps", ("-5",), "--steps: expected an integer >= 1, got -5"),
        ("--seeds", ("0",), "--seeds: expected an integer >= 1, got 0"),
        ("--eval-episodes", ("0",), "--eval-episodes: expected an integer >= 1, got 0"),
        ("--hidden", ("0",), "--hidden: expected an integer >= 1, got 0"),
        ("--chunk", ("0",), "--chunk: expected an integer >= 1, got 0"),
        ("--tanh-eps", ("1.5",), "--tanh-eps: expected a number in (0, 1), got 1.5"),
        ("--log-std-min", ("3",), "--log-std-min / --log-std-max: expected min < max"),
        ("--margin", ("0.1",), "Unrecognized options: --margin"),  # another algorithm's
        ("--q-bound", ("none",), "Unrecognized options: --q-bound"),
        ("--dataset", ("",), "--dataset is required"),
    ],
)
def test_a_bad_argument_is_one_line_before_any_work(
    demo_path, tmp_path, capsys, name, values, message
):
    out = tmp_path / "run"
    code, err = run_cli(with_flag(train_args(demo_path, out), name, *values), capsys)
    assert code == 2
    assert err.strip() == f"poil: error: {err.strip().removeprefix('poil: error: ')}"
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not out.exists()  # nothing made


def test_integer_actions_are_refused_naming_the_field(tmp_path, capsys):
    ds = controller_demonstrations(episodes=1)
    names = (
        "observations",
        "next_observations",
        "rewards",
        "terminations",
        "truncations",
        "episode_starts",
    )
    arrays = {k: getattr(ds, k) for k in names}
    path = tmp_path / "ints.npz"
    np.savez(
        path,
        format=np.array("poil-dataset/1"),
        source=np.array("t"),
        selection=np.array("all"),
        actions=np.round(ds.actions).astype(np.int64),
        **arrays,
    )
    code, err = run_cli(train_args(str(path), tmp_path / "run"), capsys)
    assert code == 2 and "field 'actions': expected shape" in err and "dtype int64" in err


@pytest.mark.parametrize("damage", ["delete", "garble", "no hdf5"])
def test_broken_minari_metadata_names_the_file(minari_root, damage):
    from poil.data.dataset import DataError
    from poil.data.loaders import load_dataset
    from tests.random_demos import write_minari_hopper

    write_minari_hopper("test/x-v0", stop_at=(5,))
    directory = minari_root / "test" / "x-v0"
    meta = directory / "data" / "metadata.json"
    if damage == "delete":
        meta.unlink()
        expected = "metadata.json: file not found"
    elif damage == "garble":
        meta.write_text(meta.read_text()[:40])
        expected = "metadata.json: expected JSON, could not parse it"
    else:
        (directory / "data" / "main_data.hdf5").unlink()
        expected = "main_data.hdf5: file not found"
    with pytest.raises(DataError, match=expected):
        load_dataset(str(directory))


def test_a_changed_dataset_is_refused_on_resume_and_eval(demo_path, tmp_path, capsys):
    data = tmp_path / "data.npz"
    shutil.copy(demo_path, data)
    out = tmp_path / "run"
    args = train_args(str(data), out)
    assert run_cli(args + ["--resume"], capsys)[0] == 0
    recorded = json.loads((out / "config.json").read_text())["data"]["sha256"]
    # another dataset at the same path
    save_npz(controller_demonstrations(episodes=1, seed=5), data)
    (out / "summary.json").unlink()  # as if interrupted
    code, err = run_cli(args + ["--resume"], capsys)
    assert code == 2 and "the data changed since the run was made" in err
    assert recorded[:16] in err and str(data) in err
    # evaluation reads the run's own policies, not the data ...
    assert run_cli(["eval", "--run", str(out), "--episodes", "1"], capsys)[0] == 0
    # ... except for a run made before poil kept them: rebuilt from its data, refused here
    (out / "policies.npz").unlink()
    code, err = run_cli(["eval", "--run", str(out)], capsys)
    assert code == 2 and "the data changed" in err


def test_output_that_cannot_be_written_is_refused_first(demo_path, tmp_path, capsys):
    a_file = tmp_path / "file"
    a_file.write_text("x")
    code, err = run_cli(train_args(demo_path, a_file), capsys)
    assert code == 2 and "expected a run directory, found a file" in err
    # Below a file no run directory can be made, for root too (CI runs as root).
    code, err = run_cli(train_args(demo_path, a_file / "run"), capsys)
    assert code == 2 and "cannot make the run directory (Not a directory)" in err
    if os.geteuid() == 0:
        pytest.skip("root writes to read-only folders")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(stat.S_IRUSR | stat.S_IXUSR)
    code, err = run_cli(train_args(demo_path, ro / "run"), capsys)
    assert code == 2 and "cannot make the run directory" in err


def test_a_collection_to_an_unwritable_place_is_refused_before_the_rollouts(tmp_path, capsys):
    from tests.expert_files import berkeley_arrays, write

    expert = write(tmp_path / "hopper.npz", berkeley_arrays())
    a_file = tmp_path / "file"
    a_file.write_text("x")
    args = ["collect", "--expert", expert, "--task", "hopper", "--episodes", "2"]
    code, err = run_cli(args + ["--out", "poil/x-v0", "--root", str(a_file)], capsys)
    assert code == 2 and "--data-root" in err and "found a file" in err
    code, err = run_cli(args + ["--out", str(a_file / "x.npz")], capsys)
    assert code == 2 and "--out" in err and "expected a directory, found a file" in err


def test_json_never_holds_nan(demo_path, tmp_path, capsys):
    """A member whose loss turns non-finite (an absurd learning rate) is marked diverged, and
    every JSON file stays valid JSON (null where a value is not finite)."""
    out = tmp_path / "run"
    args = with_flag(train_args(demo_path, out), "--lr", "1e30")
    assert run_cli(args, capsys)[0] == 0
    summary = json.loads((out / "summary.json").read_text(), parse_constant=_no_constants)
    for line in (out / "metrics.jsonl").read_text().splitlines():
        json.loads(line, parse_constant=_no_constants)
    assert any(m["diverged"] for m in summary["members"])
    assert all(g["diverged_seeds"] for g in summary["groups"])
    from poil.cli.train import format_summary

    assert "diverged: seed(s)" in format_summary(summary)  # the table says so


def _no_constants(name: str):
    raise AssertionError(f"invalid JSON constant {name}")


# ----------------------------------------------------------------- random arguments and files

_FLAGS = {
    "--steps": ["0", "-3", "20", "40", "1.5", "x"],
    "--seeds": ["0", "1", "2", "-1"],
    "--batch-size": ["0", "1", "8", "-8"],
    "--chunk": ["0", "7", "20", "1000"],
    "--hidden": ["0", "4", "8 8", "-2"],
    "--beta": ["0", "0.2", "-1", "nan", "inf", "1e3"],
    "--lam": ["0", "1", "-0.5", "nan"],
    "--lr": ["0", "3e-4", "-1", "inf"],
    "--eval-episodes": ["0", "1", "2"],
    "--eval-every": ["0", "20", "-1"],
    "--tanh-eps": ["0", "1e-6", "1", "2"],
    "--head": ["gauss", "tanh", "box"],
    "--traj": ["0", "1", "2", "9"],
    "--negative": ["sample", "mean", "both"],
}


def _corrupt(source: bytes, rng: np.random.Generator) -> bytes:
    data = bytearray(source)
    kind = rng.integers(3)
    if kind == 0:  # truncated
        return bytes(data[: int(rng.integers(0, len(data)))])
    if kind == 1:  # bytes flipped
        for i in rng.integers(0, len(data), size=int(rng.integers(1, 64))):
            data[i] ^= 0xFF
        return bytes(data)
    return bytes(rng.integers(0, 256, size=len(data), dtype=np.uint8))  # noise


def test_random_arguments_and_files_give_a_run_or_one_line(demo_path, tmp_path, capsys):
    """Seeded random argument values and corruptions of a small dataset file thrown at
    `poil train`: exit 0 with a finished run and valid JSON, or exit 2 with one line, never a
    traceback and never a half-made run directory."""
    rng = np.random.default_rng(2026)
    with open(demo_path, "rb") as f:
        source = f.read()
    outcomes = {0: 0, 2: 0}
    for case in range(40):
        out = tmp_path / f"run{case}"
        dataset = demo_path
        if case % 4 == 3:
            dataset = str(tmp_path / f"corrupt{case}.npz")
            with open(dataset, "wb") as f:
                f.write(_corrupt(source, rng))
        args = with_flag(train_args(dataset, out), "--steps", "20")
        for name in rng.choice(list(_FLAGS), size=int(rng.integers(1, 4)), replace=False):
            value = str(rng.choice(_FLAGS[name]))
            args = with_flag(args, name, *value.split())
        code, err = run_cli(args, capsys)
        assert code in (0, 2), (args, err)
        outcomes[code] += 1
        if code == 0:
            summary = json.loads((out / "summary.json").read_text(), parse_constant=_no_constants)
            assert summary["members"]
        else:
            assert "Traceback" not in err and len(err.strip().splitlines()) == 1, (args, err)
            assert not out.exists(), (args, err)
    assert outcomes[0] >= 3 and outcomes[2] >= 10  # both kinds were thrown


@pytest.mark.parametrize(
    "args, message",
    [
        (
            [
                "collect",
                "--expert",
                "e.npz",
                "--task",
                "hopper",
                "--out",
                "a/b-v0",
                "--workers",
                "0",
            ],
            "--workers: expected an integer >= 1, got 0",
        ),
        (["eval", "--run", "r", "--episodes", "0"], "--episodes: expected an integer >= 1, got 0"),
        (["expert", "train", "--out", "x", "--lr", "-1"], "--lr: expected a finite number > 0"),
        (["reproduce", "table1", "--task-cpus", "0"], "--task-cpus: expected an integer >= 1"),
        (["reproduce", "table1", "--deadline", "soon"], "deadline: expected an ISO-8601 time"),
        (
            ["reproduce", "table1", "--deadline", "2h", "--executor", "ray"],
            "--deadline: the local executor only",
        ),
        (["reproduce", "table1", "--resumable"], "--resumable: only with --deadline"),
        (["train", "--dataset", "d.npz", "--head", "box"], "invalid choice 'box' for argument"),
        (["train", "--steps", "1.5"], "Error parsing --steps"),
    ],
)
def test_every_command_checks_its_arguments_first(tmp_path, capsys, args, message, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, err = run_cli(args, capsys)
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []  # nothing made
