"""Training runs end to end: resume equals uninterrupted, summaries, bad configs, learning."""

import csv
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from poil.algos import UnknownAlgorithmError, get_algorithm
from poil.envs.tasks import UnknownTaskError
from poil.training.run import RunExistsError, TrainConfig, expand_members, train
from tests.pendulum import DEMO_TASK, tiny_config


def tiny(two_demos_path, **kw) -> TrainConfig:
    return tiny_config(two_demos_path, **kw)


def test_interrupted_then_resumed_equals_uninterrupted(two_demos_path, tmp_path):
    cfg = tiny(two_demos_path)
    full = train(cfg, tmp_path / "full", progress=False)
    assert train(cfg, tmp_path / "cut", progress=False, stop_after=20) is None
    with pytest.raises(RunExistsError, match="--resume"):
        train(cfg, tmp_path / "cut", progress=False)
    resumed = train(cfg, tmp_path / "cut", progress=False, resume=True)
    assert resumed == full
    for name in ("eval.csv", "metrics.jsonl"):
        assert (tmp_path / "full" / name).read_text() == (tmp_path / "cut" / name).read_text()
    a = np.load(tmp_path / "full" / "checkpoint.npz")
    b = np.load(tmp_path / "cut" / "checkpoint.npz")
    assert a.files == b.files
    for k in a.files:
        np.testing.assert_array_equal(a[k], b[k])


def test_checkpoints_between_evaluations_by_wall_time(two_demos_path, tmp_path, monkeypatch):
    import poil.training.run_dir as run  # RunDir.save writes the checkpoint

    cfg = tiny(two_demos_path, steps=80, eval_every=40)  # chunks end at 20, 40, 60, 80
    saved = []
    real_save = run.save_checkpoint

    def spy(path, tree, meta):
        saved.append(meta["step"])
        real_save(path, tree, meta)

    monkeypatch.setattr(run, "save_checkpoint", spy)
    full = train(cfg, tmp_path / "full", progress=False)
    assert saved == [40, 80]  # the default interval: only at evaluations here
    saved.clear()
    train(cfg, tmp_path / "every", progress=False, checkpoint_every_s=0)
    assert saved == [20, 40, 60, 80]
    # stopped between evaluations: the stop saves, and nothing computed is lost
    saved.clear()
    assert train(cfg, tmp_path / "cut", progress=False, stop_after=60) is None
    assert saved == [40, 60]
    assert train(cfg, tmp_path / "cut", progress=False, resume=True) == full
    for name in ("eval.csv", "metrics.jsonl"):
        assert (tmp_path / "full" / name).read_text() == (tmp_path / "cut" / name).read_text()


def test_run_directory_contents_and_summary(two_demos_path, tmp_path):
    cfg = tiny(two_demos_path, beta=(0.2, 1.0))
    summary = train(cfg, tmp_path / "run", progress=False)
    record = json.loads((tmp_path / "run" / "config.json").read_text())
    assert record["env_id"] == DEMO_TASK and record["versions"]["mujoco"]
    assert len(summary["members"]) == 4 and len(summary["groups"]) == 2
    rows = list(csv.DictReader((tmp_path / "run" / "eval.csv").open()))
    assert {int(r["step"]) for r in rows} == {20, 40, 60}
    assert len(rows) == 3 * 4 * 2
    m = summary["members"][0]
    returns = [float(r["return"]) for r in rows if r["member"] == "0"]
    per_step = np.array(returns).reshape(3, 2).mean(1)
    assert m["last_k"] == 3 and m["last_k_return"] == pytest.approx(per_step.mean())
    assert m["final_return"] == pytest.approx(per_step[-1])
    assert m["best_return"] == pytest.approx(per_step.max())
    g = summary["groups"][0]
    values = [x["last_k_return"] for x in summary["members"] if x["hparams"] == g["hparams"]]
    assert g["last_k_return"]["mean"] == pytest.approx(np.mean(values))
    assert g["last_k_return"]["std"] == pytest.approx(np.std(values))
    # a finished run returns its summary; a different config in the same directory is refused
    assert train(cfg, tmp_path / "run", progress=False) == summary
    with pytest.raises(RunExistsError, match="different config"):
        train(replace(cfg, batch_size=8), tmp_path / "run", progress=False)


def test_members_grid_and_bad_names(two_demos_path):
    poil = get_algorithm("poil")
    members = expand_members(
        poil, tiny(two_demos_path, seeds=3, beta=(0.1, 0.2), bc_weight=(0.0, 1.0))
    )
    assert len(members) == 12
    assert {(m.hparams["beta"], m.hparams["lam"]) for m in members} == {
        (b, lam) for b in (0.1, 0.2) for lam in (0.0, 1.0)
    }
    with pytest.raises(ValueError, match="bc has no parameter --beta"):
        expand_members(get_algorithm("bc"), tiny(two_demos_path, algo="bc", beta=(0.2,)))
    with pytest.raises(UnknownAlgorithmError, match="unknown algorithm 'nope'"):
        train(tiny(two_demos_path, algo="nope"), progress=False)
    with pytest.raises(UnknownTaskError, match="unknown task 'nope'"):
        train(tiny(two_demos_path, task="nope"), progress=False)


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["poil", "bc"])
def test_short_run_beats_random_policy(two_demos_path, tmp_path, algo):
    """A random policy balances the pendulum for about 5 steps; imitation, nearly all 1000."""
    kw = {"beta": (0.2,), "bc_weight": (0.0,)} if algo == "poil" else {}
    cfg = tiny(
        two_demos_path,
        algo=algo,
        steps=1500,
        hidden=(64, 64),
        batch_size=128,
        chunk=500,
        eval_every=500,
        eval_episodes=3,
        seeds=2,
        **kw,
    )
    summary = train(cfg, tmp_path / algo, progress=False)
    finals = [m["final_return"] for m in summary["members"]]
    # Both balance it for the whole 1000 steps here; a controller that looks at the pole's
    # angle alone scores 113-144, so the bar sits near what imitation reaches, not above it.
    assert min(finals) >= 900, finals


def test_summary_records_versions(two_demos_path, tmp_path):
    summary = train(tiny(two_demos_path, steps=20, seeds=1), tmp_path / "v", progress=False)
    for name in ("gymnasium", "gymnasium-robotics", "mujoco", "minari", "jax"):
        assert summary["versions"][name]


def test_a_run_directory_trains_in_one_process_at_a_time(two_demos_path, tmp_path):
    import fcntl

    run_dir = tmp_path / "run"
    run_dir.mkdir()
    with open(run_dir / ".lock", "a") as held:  # as another process training it would
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(RunExistsError, match="being trained by another process"):
            train(tiny(two_demos_path), run_dir, progress=False)
    assert not (run_dir / "config.json").exists()
    assert train(tiny(two_demos_path), run_dir, progress=False) is not None  # released: it trains


def test_wall_seconds_counts_a_redone_chunk_once_and_caps_pauses(tmp_path):
    from poil.training.run_dir import RunDir

    assert RunDir(tmp_path).wall_seconds() is None
    records = [
        {"step": 1000, "train_s": 50.0},  # compilation
        {"step": 2000, "train_s": 2.0, "eval_s": 1.0},
        {"step": 3000, "train_s": 2.0},  # then killed, redone after the resume:
        {"step": 3000, "train_s": 3.0},
        {"step": 4000, "train_s": 2.0, "eval_s": 1.0},
    ]
    (tmp_path / "timing.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    # train: 50 counts as the median 2.5, + 3 + 2 + 2 (the redone chunk once); eval: 1 + 1
    assert RunDir(tmp_path).wall_seconds() == 11.5


def test_only_the_run_directory_module_spells_a_run_files_name():
    """One home per run file: a second spelling of a name drifts from the first."""
    import poil.training.run_dir as run_dir

    names = [
        run_dir.CONFIG_FILE,
        run_dir.CHECKPOINT_FILE,
        run_dir.METRICS_FILE,
        run_dir.EVAL_FILE,
        run_dir.SUMMARY_FILE,
        run_dir.PREPARED_FILE,
        run_dir.TIMING_FILE,
        run_dir.EVAL_LATEST_FILE,
        *run_dir.POLICY_FILES.values(),
    ]
    src = Path(run_dir.__file__).parents[1]
    spelled = [
        f"{path.relative_to(src)}: {name}"
        for path in sorted(src.rglob("*.py"))
        if path != Path(run_dir.__file__)
        for name in names
        if name in path.read_text()
    ]
    assert spelled == []
