"""What the command line forgives and suggests (``poil.cli.spelling``), ``--reading``, and the
labels that say what a run was: each case as a newcomer typed it."""

import numpy as np
import pytest

from poil.cli import _parse, main
from poil.cli.train import EvalArgs, ExportArgs
from poil.training.config import TrainConfig, setting_flags


def refused(argv, capsys) -> str:
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    return line


@pytest.mark.parametrize("word", ["false", "False", "FALSE"])
def test_the_documented_sigmoid_false_parses_in_both_forms(word):
    assert _parse(["train", "poil", "--sigmoid", word]).config().params.sigmoid is False
    assert _parse(["train", "--algo", "poil", "--sigmoid", word]).config().params.sigmoid is False
    default = _parse(["train", "poil", "--sigmoid", "true"]).config()
    assert default.params.sigmoid is None  # the default


@pytest.mark.parametrize(
    ("argv", "said"),
    [
        (["train", "poil", "--lam", "0"], "(--lam is --bc-weight here)"),
        (["train", "mcnn", "--lam", "2"], "(--lam is --distance-scale here)"),
        (["train", "poil", "--seed", "3"], "(did you mean --seeds?)"),
        (["train", "pol"], "poil: error: no algorithm 'pol' (did you mean 'poil'?)"),
        (["trian"], "(did you mean 'train'?)"),
        (["train", "--algo", "pol", "--dataset", "x"], "algorithm 'pol' (did you mean 'poil"),
    ],
)
def test_a_near_miss_gets_a_hint(argv, said, capsys):
    assert said in refused(argv, capsys)


def test_a_run_is_taken_the_same_way_by_eval_and_export():
    assert _parse(["eval", "runs/x"]) == EvalArgs(run="runs/x")
    assert _parse(["eval", "p.npz"]) == EvalArgs(policy="p.npz")
    assert _parse(["eval", "--run", "runs/x"]) == EvalArgs(run="runs/x")
    expected = ExportArgs(run="runs/x", out="p.npz")
    assert _parse(["export", "--run", "runs/x", "--out", "p.npz"]) == expected
    assert _parse(["export", "runs/x", "--out", "p.npz"]) == expected


def test_what_is_not_a_run_or_a_policy_file_is_said_in_one_line(tmp_path, capsys):
    log = tmp_path / "train.log"
    log.write_text("not an archive")
    (tmp_path / "empty").mkdir()
    assert refused(["eval", str(tmp_path / "empty")], capsys) == (
        f"poil: error: {tmp_path / 'empty'} is not a run directory (no config.json)"
    )
    assert refused(["eval", "--run", str(log)], capsys).endswith("is not a run directory (a file)")
    assert refused(["export", str(tmp_path / "nope"), "--out", "p.npz"], capsys).endswith(
        "nope: no such run directory or policy file"
    )
    said = refused(["eval", "--policy", str(log)], capsys)
    assert said == f"poil: error: {log} is not a .npz archive (a poil-policy/1 file: `poil export`)"
    pickled = tmp_path / "pickled.npz"
    np.savez(pickled, format=np.array([{}], dtype=object))
    said = refused(["eval", "--policy", str(pickled)], capsys)
    assert said.endswith(
        "not a readable poil-policy/1 file: it holds pickled objects, never loaded"
    )
    assert "allow_pickle" not in said


@pytest.mark.parametrize("name", ["H1ε", "H1eps", "H1e"])
def test_a_reading_sets_its_fields_which_config_json_records(name):
    cfg = _parse(["train", "poil", "--reading", name, "--dataset", "d"]).config()
    assert (cfg.head, cfg.tanh_eps, cfg.params.negative_grad) == ("tanh", 1e-3, "detach")
    assert "reading" not in cfg.to_json()  # the fields themselves, not the name
    # BC has no negative: only the policy's fields.
    bc = _parse(["train", "bc", "--reading", name, "--dataset", "d"]).config()
    assert (bc.head, bc.tanh_eps, bc.to_json()["negative_grad"]) == ("tanh", 1e-3, None)
    h5 = _parse(["train", "poil", "--reading", "H5", "--dataset", "d"]).config()
    assert h5.params.lr == (1e-3,)
    r0 = _parse(["train", "poil", "--reading", "R0", "--dataset", "d"]).config()
    assert r0 == TrainConfig(dataset="d")


@pytest.mark.parametrize(
    ("argv", "said"),
    [
        (
            ["--reading", "H1ε", "--tanh-eps", "0.01"],
            "--tanh-eps 0.01: --reading H1ε sets --tanh-eps 0.001 (leave it out, or drop "
            "--reading)",
        ),
        (["--reading", "H2"], "--reading H2: a reading of the demonstrations (demonstrations of"),
        (
            ["--reading", "H1x"],
            "--reading H1x: unknown reading (did you mean 'H1'?): expected",
        ),
    ],
)
def test_a_reading_that_cannot_apply_is_refused(argv, said, capsys):
    assert said in refused(["train", "poil", "--dataset", "d", *argv], capsys)


def test_a_runs_label_names_its_head_clamp_and_negative_under_the_algorithms_names():
    assert setting_flags(TrainConfig()) == ""
    h1e = TrainConfig.build(head="tanh", tanh_eps=1e-3, negative_grad="detach")
    assert setting_flags(h1e) == "--head tanh --tanh-eps 0.001 --negative-grad detach"
    assert setting_flags(TrainConfig(tanh_eps=1e-3)) == ""  # the clamp of a tanh head only
    mcnn = TrainConfig.build(algo="mcnn", memory_frac=0.2, hidden=(64,))
    assert setting_flags(mcnn) == "--hidden 64 --memory-frac 0.2"
    assert setting_flags(TrainConfig.build(sigmoid=False)) == "--sigmoid false"


def test_one_policys_evaluation_shows_the_spread_over_its_episodes():
    from poil.policy import format_evaluation

    member = {"seed": 0, "hparams": {"beta": 1.0, "lam": 0.0}, "return_mean": 732.0}
    member |= {"return_std": 1099.6, "score": None, "length_mean": 80.0}
    out = {"algo": "poil", "task": "door", "env_id": "AdroitHandDoor-v1", "which": "last"}
    out |= {"episodes": 3, "eval_seed": 0, "deterministic": False, "members": [member]}
    out |= {"setting": "--head tanh", "reference_scores": {"source": None}}
    table = format_evaluation(out)
    assert table.splitlines()[0].startswith("poil on door (AdroitHandDoor-v1), --head tanh, last")
    assert "| hparams | seeds | return (± std over 3 episodes) | score | length |" in table
    assert "| beta=1, bc_weight=0 | 1 | 732.0 ± 1099.6 | n/a | 80.0 |" in table
    two = {**out, "members": [member, {**member, "seed": 1, "return_mean": 700.0}]}
    assert "| return (± std over seeds) |" in format_evaluation(two)
    assert "| beta=1, bc_weight=0 | 2 | 716.0 ± 16.0 |" in format_evaluation(two)


def test_a_clamp_that_cuts_many_demonstrated_actions_is_warned_of_with_its_cost():
    from poil.nets.policy import clamped_actions_warning

    actions = np.zeros((100, 2))
    actions[:16, 0] = 1.0  # 8% of the values at +1
    said = clamped_actions_warning(actions, 1e-6)
    assert said.startswith("8% of the demonstrations' action values are at the bounds (beyond ")
    assert "log(1 - a²) = -13.1 to log pi(a_E|s)" in said
    assert "log(1 - a²) = -6.2" in clamped_actions_warning(actions, 1e-3)
    assert clamped_actions_warning(actions[16:], 1e-6) is None  # none at the bounds
    actions[:2, 0], actions[2:, 0] = 1.0, 0.0  # 1%: not warned
    assert clamped_actions_warning(actions, 1e-6) is None


def test_a_finished_run_rerun_says_nothing_was_trained_and_refuses_changed_data(tmp_path, capsys):
    from poil.data.loaders import save_npz
    from tests.pendulum import controller_demonstrations, train_args

    demo = tmp_path / "pendulum.npz"
    save_npz(controller_demonstrations(episodes=1), demo)
    run = tmp_path / "run"
    main(train_args(str(demo), run))
    capsys.readouterr()
    main(train_args(str(demo), run))
    said = capsys.readouterr()
    assert said.err.splitlines() == [
        f"poil: {run} already finished at step 40: nothing trained (--out another folder to "
        "train again, or a larger --steps with --resume to go on); its summary:"
    ]
    assert "| beta=0.2, bc_weight=0, lr=0.0003 | 2 |" in said.out
    # Another config in the same folder: each differing field named.
    line = refused([*train_args(str(demo), run), "--steps", "60", "--seeds", "3"], capsys)
    assert "(--steps: 40 recorded, 60 given; --seeds: 2 recorded, 3 given); use another --out" in (
        line
    )
    # The data at that path changed since: refused, as a resume is.
    save_npz(controller_demonstrations(episodes=1, seed=5), demo)
    assert "the data changed since the run was made" in refused(train_args(str(demo), run), capsys)


def test_table_status_and_plot_on_a_store_that_is_not_there_exit_2_naming_it(tmp_path, capsys):
    store = tmp_path / "table1" / "full" / "results.csv"
    said = f"no results store {store} for table1 at scale full"
    results = ["--results", str(tmp_path)]
    assert said in refused(["table", "table1", "--scale", "full", *results], capsys)
    assert said in refused(["plot", "table1", "--scale", "full", *results], capsys)
    assert said in refused(["compare", "table1:full:BC", "table1:full", *results], capsys)
    with pytest.raises(SystemExit) as e:
        main(["status", "table1", "--scale", "full", *results, "--work", str(tmp_path / "w")])
    assert e.value.code == 2
    first = capsys.readouterr().out.splitlines()[0]
    assert first.startswith("table1 at scale full: 0 of 45 groups done")
    assert first.endswith(
        f" No results store {store} yet and no run directory of it in {tmp_path / 'w'}."
    )


def test_collect_and_train_name_the_minari_root_the_same_way(tmp_path, monkeypatch, capsys):
    from poil import embedded
    from poil.data.loaders import load_dataset

    monkeypatch.delenv("MINARI_DATASETS_PATH", raising=False)
    root = str(tmp_path / "minari")
    expert = str(embedded.expert_path("hopper"))
    collect = ["collect", "--expert", expert, "--task", "hopper", "--episodes", "2"]
    main([*collect, "--out", "poil/hop-v0", "--data-root", root, "--no-progress"])
    path, said = capsys.readouterr().out.splitlines()
    returns = load_dataset(path).episode_returns()
    assert said == (
        f"2 episodes: return {returns.mean():.1f} ± {returns.std():.1f} (std over episodes), "
        f"min {returns.min():.1f}, max {returns.max():.1f}"
    )
    assert returns.min() < returns.max()  # two episodes, two returns
    tiny = ["--steps", "4", "--chunk", "2", "--seeds", "1", "--hidden", "8", "--eval-every", "0"]
    tiny += ["--eval-dense-window", "0", "--eval-episodes", "1", "--no-progress"]
    out = ["--out", str(tmp_path / "run")]
    main(["train", "bc", "--dataset", "poil/hop-v0", "--data-root", root, *tiny, *out])
    assert "bc on hopper (Hopper-v5)" in capsys.readouterr().out
    # Without the root: the ids that root holds are not listed, the default's are; an id of
    # poil's own is made with poil collect, only Minari's namespaces are downloaded.
    said = refused(["train", "bc", "--dataset", "poil/hop-v1", "--data-root", root], capsys)
    assert f"poil/hop-v1: Minari dataset not in {root} (it holds poil/hop-v0; the root is " in said
    assert "`poil collect --expert FILE.npz --task TASK --out poil/hop-v1` makes it" in said
    said = refused(["train", "bc", "--dataset", "D4RL/door/expert-v2", "--data-root", root], capsys)
    assert "`minari download D4RL/door/expert-v2` on a machine with internet" in said
    # The same dataset again, without --overwrite: the flag, not Python's spelling.
    said = refused([*collect, "--out", "poil/hop-v0", "--root", root, "--no-progress"], capsys)
    assert said.endswith(
        "already exists at " + f"{root}/poil/hop-v0; pass --overwrite (or another --out)"
    )
