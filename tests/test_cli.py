"""The ``poil`` command, in process."""

import json

import pytest

from pendulum import DEMO_TASK, controller_demonstrations
from poil.cli import main
from poil.data.loaders import save_npz


@pytest.fixture(scope="module")
def demo_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli") / "pendulum.npz"
    save_npz(controller_demonstrations(episodes=1), path)
    return str(path)


def train_args(demo_path, out, *extra):
    return [
        "train",
        "--algo",
        "poil",
        "--task",
        DEMO_TASK,
        "--dataset",
        demo_path,
        "--traj",
        "1",
        "--steps",
        "40",
        "--seeds",
        "2",
        "--beta",
        "0.2",
        "0.5",
        "--hidden",
        "8",
        "--batch-size",
        "8",
        "--chunk",
        "20",
        "--eval-every",
        "20",
        "--eval-dense-every",
        "0",
        "--eval-episodes",
        "1",
        "--no-progress",
        "--out",
        str(out),
        *extra,
    ]


def test_train_then_eval(demo_path, tmp_path, capsys):
    main(train_args(demo_path, tmp_path / "run"))
    printed = capsys.readouterr().out
    assert "| beta=0.2, lam=0, lr=0.0003 | 2 |" in printed
    assert "| beta=0.5, lam=0, lr=0.0003 | 2 |" in printed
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
        main(["train", "--help"])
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
    from poil.algos import REGISTRY

    with pytest.raises(SystemExit):
        main(["train", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    algo_help = text[text.index("--algo") : text.index("--task")]
    assert all(name in algo_help for name in REGISTRY)
    for name, entry in REGISTRY.items():
        for field, value in vars(entry.default_hparams()).items():
            flag = "--" + field.replace("_", "-")
            start = text.index(f"{flag} {{None}}|")
            doc = text[start : start + 400]
            want = f"{value:g}" if field != "lr" or value != 3e-4 else "0.0003"
            assert want in doc, (name, field, value)
