"""The ``poil`` command, in process."""

import json

import pytest

from poil.cli import main
from tests.pendulum import DEMO_TASK, train_args


def test_train_then_eval(demo_path, tmp_path, capsys):
    main(train_args(demo_path, tmp_path / "run"))
    printed = capsys.readouterr().out
    assert "| beta=0.2, bc_weight=0, lr=0.0003 | 2 |" in printed  # poil's own names
    assert "| beta=0.5, bc_weight=0, lr=0.0003 | 2 |" in printed
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert len(summary["members"]) == 4
    main(["eval", "--run", str(tmp_path / "run"), "--episodes", "2", "--json"])
    result = json.loads(capsys.readouterr().out)
    assert result["step"] == 40 and len(result["members"]) == 4


@pytest.mark.parametrize(
    "change, message",
    [
        (("--algo", "nope"), "unknown algorithm 'nope'"),
        (("--task", "nope"), "unknown task 'nope'"),
        (("--dataset", "/nonexistent/d.npz"), "/nonexistent/d.npz"),
        (("--traj", "7"), "traj=7"),
    ],
)
def test_bad_input_exits_with_a_clear_message(demo_path, tmp_path, capsys, change, message):
    args = train_args(demo_path, tmp_path / "bad")
    i = args.index(change[0])
    args[i + 1] = change[1]
    with pytest.raises(SystemExit) as exc:
        main(args)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_help_documents_fields(capsys):
    with pytest.raises(SystemExit):
        main(["train", "poil", "--help"])
    text = capsys.readouterr().out
    assert "--negative-grad" in text and "1-based" in text


def test_expert_train_and_export_commands(tmp_path, capsys):
    out = tmp_path / "expert"
    main(
        [
            "expert",
            "train",
            "--task",
            DEMO_TASK,
            "--steps",
            "100",
            "--hidden",
            "8",
            "--eval-every",
            "100",
            "--no-progress",
            "--out",
            str(out),
        ]
    )
    last = json.loads(capsys.readouterr().out)
    assert last["step"] == 100
    main(["expert", "export", str(out), "--out", str(tmp_path / "actor.npz")])
    assert (tmp_path / "actor.npz").exists()


def test_help_lists_the_algorithms_and_their_defaults(capsys):
    """`poil train --help` lists every algorithm; `poil train NAME --help` shows each of its
    hyper-parameters with the default it trains with."""
    from poil.algos import REGISTRY

    with pytest.raises(SystemExit):
        main(["train", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert all(name in text for name in REGISTRY)
    for name, entry in REGISTRY.items():
        with pytest.raises(SystemExit):
            main(["train", name, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        for field, value in vars(entry.default_hparams()).items():
            flag = "--" + field.replace("_", "-")
            start = text.index(f"{flag} [FLOAT [FLOAT ...]]")
            doc = text[start : start + 400]
            assert f"(default: {value})" in doc, (name, field, value)


def test_each_algorithm_has_a_command_of_its_own(demo_path, tmp_path, capsys):
    """`poil train NAME` shows only that algorithm's fields, under names that say what they are,
    with its defaults; it refuses another algorithm's field; and a command line written in the
    old form (`poil train --algo NAME` and the shared names) is read as `poil train NAME`, or
    refused with the name to use."""
    from poil.cli import _parse

    with pytest.raises(SystemExit):
        main(["train", "mcnn", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--distance-scale" in text and "--memory-frac" in text and "--lam" not in text
    assert "--beta" not in text and "--negative-grad" not in text
    with pytest.raises(SystemExit):
        main(["train", "poil", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--bc-weight [FLOAT [FLOAT ...]] lambda of Eq. 5" in text and "(default: 0.2)" in text
    assert "--memory-frac" not in text
    with pytest.raises(SystemExit) as err:
        main(["train", "poil", "--dataset", str(demo_path), "--memory-frac", "0.2"])
    assert err.value.code == 2 and "--memory-frac" in capsys.readouterr().err

    common = ["--task", DEMO_TASK, "--dataset", str(demo_path), "--steps", "20"]
    recorded = [  # the own names, and the record they make (the run directory's digest)
        (["poil", "--bc-weight", "0", "1"], {"lam": (0.0, 1.0)}),
        (["poil", "--beta", "0.2"], {"beta": None}),  # a default is left unset
        (["mcnn", "--distance-scale", "0.5"], {"lam": (0.5,)}),
        (
            ["odice", "--residual-weight", "0.3", "--backward-weight", "2"],
            {"lam": (0.3,), "eta": (2.0,)},
        ),
        (
            ["poil", "--no-sigmoid", "--negative-grad", "detach"],
            {"sigmoid": False, "negative_grad": "detach"},
        ),
        (["iq_learn", "--temperature", "0.1"], {"alpha": (0.1,)}),
    ]
    for own, record in recorded:
        cfg = _parse(["train", *own, *common]).config()
        assert {k: cfg.to_json()[k] for k in record} == record, own
        old = _parse(["train", "--algo", own[0], *own[1:], *common]).config()
        assert old == cfg and old.digest() == cfg.digest(), own
    with pytest.raises(SystemExit) as err:
        main(["train", "--algo", "poil", "--lam", "0", *common])
    assert err.value.code == 2 and "(--lam is --bc-weight here)" in capsys.readouterr().err
    out = tmp_path / "run"
    main(
        [
            "train",
            "bc",
            *common,
            "--eval-every",
            "20",
            "--seeds",
            "1",
            "--no-progress",
            "--out",
            str(out),
        ]
    )
    assert json.loads((out / "config.json").read_text())["config"]["algo"] == "bc"


def test_the_cli_choices_are_those_of_the_modules_behind_them():
    """The CLI spells some choices as Literals of its own (it imports the heavy modules only when
    a command runs); they must stay the choices those modules accept."""
    import typing

    import poil.cli.reproduce as cli
    from poil.reproduce.compare_stores import METRICS
    from poil.reproduce.experiments import SCALES

    def choices(cls: type, field: str) -> tuple:
        return typing.get_args(typing.get_type_hints(cls)[field])

    assert choices(cli.CompareArgs, "metric") == METRICS
    assert set(choices(cli.ExperimentArgs, "scale")) == set(SCALES)
    assert set(choices(cli.StatusArgs, "scale")) == set(SCALES)


@pytest.mark.parametrize(
    "argv",
    [
        ["beyond", "--help"],
        ["status", "table1:full", "--brief", "--work", "{tmp}", "--results", "{tmp}"],
    ],
)
def test_a_reader_that_went_away_stops_poil_quietly(argv, tmp_path):
    """``poil ... | head``: writing to a pipe nobody reads ends poil with 128 + SIGPIPE and
    no traceback."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    from poil.cli import READER_GONE

    poil = str(Path(sys.executable).with_name("poil"))
    read, write = os.pipe()
    os.close(read)  # the reader is gone before poil writes a line
    try:
        done = subprocess.run(
            [poil, *(a.replace("{tmp}", str(tmp_path)) for a in argv)],
            stdout=write,
            stderr=subprocess.PIPE,
            text=True,
            timeout=120,
        )
    finally:
        os.close(write)
    assert done.returncode == READER_GONE
    assert done.stderr == ""
