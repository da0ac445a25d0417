"""A task's own gymnasium id on the command line is the task
(``poil.envs.tasks.resolve_task``), with a note; ``--raw-env`` keeps the id as gymnasium
registers it."""

from __future__ import annotations

import json

import pytest

from poil.cli import _parse, main
from poil.data.loaders import save_npz
from poil.envs.tasks import (
    D4RL_SOURCE,
    TASKS,
    PenDropTermination,
    get_task,
    resolve_task,
    time_limit,
    wrapper_chain,
)
from tests.random_demos import random_demonstrations

PEN_NOTE = (
    "AdroitHandPen-v1 is task 'pen' (100 steps, ends when the pen drops, D4RL reference "
    "scores): using it; --raw-env keeps gymnasium's AdroitHandPen-v1 (200 steps, no "
    "reference scores)"
)


def _ends_when_the_pen_drops(task) -> bool:
    env = task.make_env()
    try:
        return any(isinstance(w, PenDropTermination) for w in wrapper_chain(env)[0])
    finally:
        env.close()


def test_a_tasks_gymnasium_id_is_the_task():
    pen, note = resolve_task("AdroitHandPen-v1")
    assert pen is TASKS["pen"] and note == PEN_NOTE  # pen, not pen-200
    assert time_limit(pen.make_env()) == 100 and _ends_when_the_pen_drops(pen)
    hopper, note = resolve_task("Hopper-v5")
    assert hopper is TASKS["hopper"] and note == (
        "Hopper-v5 is task 'hopper' (1000 steps, D4RL reference scores): using it; --raw-env "
        "keeps gymnasium's Hopper-v5 (1000 steps, no reference scores)"
    )
    assert resolve_task("Hopper-v4")[0] is TASKS["hopper-v4"]
    assert resolve_task("door") == (TASKS["door"], None)
    other, note = resolve_task("InvertedPendulum-v5")  # no task's: a task of its own, quietly
    assert (other.name, other.ref_source, note) == ("InvertedPendulum-v5", None, None)


def test_raw_env_keeps_the_gymnasium_id():
    raw, note = resolve_task("AdroitHandPen-v1", raw=True)
    assert (raw.name, raw.env_id, raw.ref_source, note) == (
        "AdroitHandPen-v1",
        "AdroitHandPen-v1",
        None,
        None,
    )
    assert time_limit(raw.make_env()) == 200 and not _ends_when_the_pen_drops(raw)
    with pytest.raises(ValueError, match=r"--raw-env: 'pen' is a poil task.*--task AdroitHandPen"):
        resolve_task("pen", raw=True)


def test_the_command_line_maps_the_id_unless_raw_env(capsys):
    args = ["train", "--task", "AdroitHandPen-v1", "--dataset", "d.npz"]
    assert _parse(args).config().task == "pen"
    assert _parse(["train", "bc", *args[1:]]).config().task == "pen"
    raw = _parse([*args, "--raw-env"]).config()
    assert raw.task == "AdroitHandPen-v1"
    assert raw.default_run_dir().name.startswith("poil_AdroitHandPen-v1_all_")
    assert _parse(["expert", "train", "--task", "Hopper-v5", "--out", "x"]).config().task == (
        "hopper"
    )
    for bad, message in (
        (["eval", "--policy", "p.npz", "--raw-env"], "--raw-env: only with --task"),
        (["train", "--task", "pen", "--raw-env", "--dataset", "d.npz"], "--raw-env: 'pen'"),
    ):
        with pytest.raises(SystemExit):
            main(bad)
        assert message in capsys.readouterr().err


def test_a_pen_run_of_the_id_trains_and_evaluates_as_pen(tmp_path, capsys):
    demo = tmp_path / "pen.npz"
    save_npz(random_demonstrations("pen", 100), demo)
    run, policy = tmp_path / "run", tmp_path / "pen-policy.npz"
    tiny = ["--steps", "20", "--chunk", "20", "--seeds", "1", "--hidden", "8"]
    tiny += ["--batch-size", "8", "--eval-dense-every", "0", "--eval-episodes", "1"]
    main(
        ["train", "--task", "AdroitHandPen-v1", "--dataset", str(demo), "--out", str(run)]
        + tiny
        + ["--no-progress"]
    )
    out = capsys.readouterr()
    assert (
        out.err.count(PEN_NOTE) == 1
        and "poil on pen (AdroitHandPen-v1), --hidden 8; scores" in out.out
    )
    record = json.loads((run / "config.json").read_text())
    assert record["config"]["task"] == "pen" and record["max_episode_steps"] == 100
    main(["export", str(run), "--out", str(policy)])
    capsys.readouterr()

    def evaluate(*extra: str) -> tuple[dict, str]:
        main(["eval", "--policy", str(policy), "--episodes", "2", "--json", *extra])
        out = capsys.readouterr()
        return json.loads(out.out), out.err

    pen, err = evaluate("--task", "AdroitHandPen-v1")
    assert err.count(PEN_NOTE) == 1 and pen["task"] == "pen"
    assert pen["members"][0]["length_mean"] <= 100 and pen["members"][0]["score"] is not None
    raw, err = evaluate("--task", "AdroitHandPen-v1", "--raw-env")
    assert "AdroitHandPen-v1 is task" not in err and raw["task"] == "AdroitHandPen-v1"
    assert raw["members"][0]["length_mean"] == 200 and raw["members"][0]["score"] is None
    assert raw["reference_scores"]["source"] is None


def test_mujocos_compiler_warning_shows_once_however_many_envs_are_made(monkeypatch):
    """mujoco 4 deprecates half_cheetah.xml's ``settotalmass``: one warning for three
    environments, not three printed lines; a handler the user set gets every message."""
    import warnings

    import mujoco

    from poil.envs import tasks

    monkeypatch.setattr(tasks, "_MUJOCO_WARNED", set())
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        envs = [TASKS["halfcheetah"].make_env() for _ in range(3)]
    assert [str(w.message) for w in caught if w.category is tasks.MujocoWarning] == [
        str(caught[0].message)
    ]
    assert "settotalmass" in str(caught[0].message)
    assert mujoco.get_mju_user_warning() is None  # MuJoCo's own handler back
    mine: list[str] = []
    mujoco.set_mju_user_warning(mine.append)
    try:
        envs.append(TASKS["halfcheetah"].make_env())
    finally:
        mujoco.set_mju_user_warning(None)
    assert len(mine) == 1 and "settotalmass" in mine[0]
    for env in envs:
        env.close()


# Typed from the published sources, not from poil: D4RL's d4rl/infos.py (REF_MIN_SCORE and
# REF_MAX_SCORE, the -random-v0 and -expert-v0 returns of the MuJoCo tasks) and
# d4rl/hand_manipulation_suite/__init__.py (the Adroit tasks'), which every D4RL normalised
# score, the paper's included, is computed with.
D4RL_REFERENCES = {
    "halfcheetah": (-280.178953, 12135.0),
    "hopper": (-20.272305, 3234.3),
    "walker2d": (1.629008, 4592.3),
    "door": (-56.512833, 2880.5693087298737),
    "hammer": (-274.856578, 12794.134825156867),
    "pen": (96.262799, 3076.8331017826877),
    "relocate": (-6.425911, 4233.877797728884),
}


@pytest.mark.parametrize("name", sorted(D4RL_REFERENCES))
def test_reference_scores_are_d4rls_published_ones(name):
    low, high = D4RL_REFERENCES[name]
    for task in [get_task(name)] + ([get_task(f"{name}-v4")] if name in MUJOCO else []):
        assert task.reference_scores == {"min": low, "max": high, "source": D4RL_SOURCE}
        assert task.normalized_score(low) == 0.0
        assert task.normalized_score(high) == pytest.approx(100.0, abs=1e-12)


# One hand-computed value a task: 100 * (R - min) / (max - min) for a round return R.
HAND_SCORES = {
    "halfcheetah": (5000.0, 42.53002694),
    "hopper": (1000.0, 31.34889040),
    "walker2d": (2000.0, 43.53113075),
    "door": (1000.0, 35.97151125),
    "hammer": (1000.0, 9.75481993),
    "pen": (1000.0, 30.32094899),
    "relocate": (1000.0, 23.73476006),
}
MUJOCO = ("halfcheetah", "hopper", "walker2d")


@pytest.mark.parametrize("name", sorted(HAND_SCORES))
def test_normalized_score_at_a_hand_computed_value(name):
    ret, score = HAND_SCORES[name]
    assert get_task(name).normalized_score(ret) == pytest.approx(score, abs=1e-6)
    # Increasing in the return: a swapped min and max would make it fall.
    assert get_task(name).normalized_score(ret + 1.0) > score
