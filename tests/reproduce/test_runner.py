"""``poil reproduce`` (``poil.reproduce.runner``): each group's training config, selection by
task and method, resume without lost or duplicated rows, the Ray executor, and the groups
another process, another experiment's store or a store alone holds."""

import json
import shutil

import pytest

from poil.reproduce import experiments as ex
from poil.reproduce.render import render
from poil.reproduce.runner import reproduce, train_config
from poil.reproduce.store import read_store
from poil.reproduce.work import group_dir
from poil.training.run import train
from tests.reproduce.data_locks import hold_data_lock, two_datasets, wait_for
from tests.store_rows import row_key


def test_reduced_scale_shortens_training_but_keeps_the_demonstrations():
    # Table 4 varies the number of demonstrations: every row must train on its own count.
    t4 = ex.groups(ex.get_experiment("table4").cells)
    reduced = [train_config(g, ex.SCALES["reduced"], "d") for g in t4]
    assert {c.steps for c in reduced} == {20_000}
    assert sorted({c.demos for c in reduced}) == [100, 500, 1000, 2000, 4000, 5000]
    assert {train_config(g, ex.SCALES["smoke"], "d").demos for g in t4} == {3}


def test_groups_are_selected_by_task_and_method():
    from poil.reproduce.runner import select

    t1 = ex.groups(ex.get_experiment("table1").cells)
    bc = select(t1, "table1", ("hopper",), ("BC",))
    assert [(g.cells[0].task, g.cells[0].algo, g.cells[0].traj) for g in bc] == [
        ("hopper", "bc", t) for t in (1, 2, 3)
    ]
    poil = select(t1, "table1", (), ("POIL λ=1",))  # the whole program, λ=0 members too
    assert len(poil) == 9 and all(
        {c.method for c in g.cells} == {"POIL λ=1", "POIL λ=0"} for g in poil
    )
    assert select(t1, "table1", (), ()) == t1
    with pytest.raises(ValueError, match=r"table1: unknown task \['door'\]"):
        select(t1, "table1", ("door",), ())
    with pytest.raises(ValueError, match="unknown method \\['POIL'\\]: expected some of"):
        select(t1, "table1", (), ("POIL",))


def test_reproduce_resumes_without_lost_or_duplicated_rows(tiny):
    exp = ex.get_experiment("tiny")
    first = ex.groups(exp.cells)[0]
    # Interrupt the first group half-way, as a kill would.
    dataset_root = tiny["data_root"]
    from poil.reproduce.data import ensure_data

    sc = ex.SCALES["smoke"]
    dataset = ensure_data(first.cells[0], sc, tiny["experts"], dataset_root)
    train(
        train_config(first, sc, dataset),
        group_dir(tiny["work"], "smoke", first),
        progress=False,
        stop_after=20,
    )
    store = reproduce("tiny", "smoke", progress=False, **{k: str(v) for k, v in tiny.items()})
    rows = read_store(store)
    keys = [row_key(r) for r in rows]
    assert len(keys) == len(set(keys))  # no duplicates
    # Every row of an uninterrupted run, per-step ones included, with its numbers ...
    fresh = {
        **tiny,
        "work": tiny["work"].with_name("fresh-work"),
        "results": tiny["results"].with_name("fresh-results"),
    }
    reference = read_store(
        reproduce("tiny", "smoke", progress=False, **{k: str(v) for k, v in fresh.items()})
    )
    assert sorted((row_key(r), r["value"]) for r in rows) == sorted(
        (row_key(r), r["value"]) for r in reference
    )
    # ... by a resume from the step-20 checkpoint, not a restart: no step logged twice.
    timing = group_dir(tiny["work"], "smoke", first) / "timing.jsonl"
    steps = [json.loads(line).get("step") for line in timing.read_text().splitlines()]
    steps = [s for s in steps if s is not None]
    assert steps[0] == 20 and steps == sorted(set(steps)) and steps[-1] == sc.steps
    last10 = [r for r in rows if r["metric"] == "last10_return"]
    assert sorted((r["method"], r["seed"]) for r in last10) == sorted(
        (m, s) for m in ("BC", "POIL λ=0", "POIL λ=1") for s in (0, 1)
    )
    # A second call finds everything finished (trains nothing) and rewrites the same rows.
    import poil.reproduce.runner as runner

    def no_training(*args, **kwargs):
        raise AssertionError("a finished group was trained again")

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(runner, "run_group", no_training)
        again = read_store(
            reproduce("tiny", "smoke", progress=False, **{k: str(v) for k, v in tiny.items()})
        )
    assert [row_key(r) for r in again] == keys and [r["value"] for r in again] == [
        r["value"] for r in rows
    ]
    markdown, _ = render("tiny", "smoke", tiny["results"])
    assert "missing" in markdown and "Scale **smoke**" in markdown
    prov = json.loads((tiny["results"] / "tiny" / "smoke" / "provenance.json").read_text())
    assert len(prov["groups"]) == 2 and all(g["poil_commit"] for g in prov["groups"].values())


def test_ray_executor_gives_the_local_rows(tiny, tmp_path, monkeypatch):
    ray = pytest.importorskip("ray")
    from poil.devices import current_layout

    # Ray starts its workers at nice 15, which starves them on a busy 2-core machine.
    monkeypatch.setenv("RAY_worker_niceness", "0")
    local = read_store(
        reproduce("tiny", "smoke", progress=False, **{k: str(v) for k, v in tiny.items()})
    )
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        remote = {**tiny, "work": tmp_path / "ray-work", "results": tmp_path / "ray-results"}
        here = current_layout()  # the local run's: its devices on this process's cores
        store = reproduce(
            "tiny",
            "smoke",
            executor="ray",
            layout=here,
            task_cpus=here.xla_threads,
            pin=False,
            progress=False,
            **{k: str(v) for k, v in remote.items()},
        )
    finally:
        ray.shutdown()
    rows = read_store(store)
    assert sorted(row_key(r) for r in rows) == sorted(row_key(r) for r in local)
    by_key = {row_key(r): r["value"] for r in local}
    assert all(by_key[row_key(r)] == r["value"] for r in rows)  # same seeds, same numbers


def test_running_some_methods_keeps_the_others_rows(tiny):
    args = {k: str(v) for k, v in tiny.items()}
    first = reproduce(
        "tiny", "smoke", only_methods=("BC",), progress=False, render_each=True, **args
    )
    # Rendered with the store after the group, before any other method has run.
    table = (first.parent / "table.md").read_text()
    assert "| BC | POIL λ=1 | POIL λ=0 |" in table and "not run" in table
    assert (first.parent / "learning_curves.png").stat().st_size > 0
    store = reproduce("tiny", "smoke", only_methods=("POIL λ=0",), progress=False, **args)
    methods = {r["method"] for r in read_store(store)}
    assert methods == {"BC", "POIL λ=0", "POIL λ=1"}
    prov = json.loads((store.parent / "provenance.json").read_text())
    assert len(prov["groups"]) == 2
    assert all(g["wall_s"] > 0 and g["cpu_cores"] >= 1 for g in prov["groups"].values())


def test_a_group_another_process_trains_is_left_to_it(tiny):
    from poil.io import try_lock

    args = {k: str(v) for k, v in tiny.items()}
    bc = ex.groups(ex.get_experiment("tiny").cells)[0]
    assert [c.method for c in bc.cells] == ["BC"]
    run_dir = group_dir(tiny["work"], "smoke", bc)
    run_dir.mkdir(parents=True)
    held = try_lock(run_dir / ".lock")  # as the other process's train() holds it
    try:
        store = reproduce("tiny", "smoke", progress=False, **args)
    finally:
        held.close()
    assert {r["method"] for r in read_store(store)} == {"POIL λ=0", "POIL λ=1"}
    assert not (run_dir / "summary.json").exists()
    store = reproduce("tiny", "smoke", progress=False, **args)
    assert {r["method"] for r in read_store(store)} == {"BC", "POIL λ=0", "POIL λ=1"}


def test_a_group_whose_data_is_being_collected_runs_after_the_others(tiny, monkeypatch):
    import threading

    busy, free = two_datasets(monkeypatch)
    busy_group, free_group = ex.groups((busy, free))
    args = {k: str(v) for k, v in tiny.items()}
    held = hold_data_lock(tiny["data_root"] / busy.data.dataset_id)
    try:
        worker = threading.Thread(target=lambda: reproduce("pair", "smoke", progress=False, **args))
        worker.start()
        free_summary = group_dir(tiny["work"], "smoke", free_group) / "summary.json"
        wait_for(free_summary.exists, worker)
        # The second group trained while the first one's data was another process's to make.
        assert free_summary.exists() and worker.is_alive()
        assert not group_dir(tiny["work"], "smoke", busy_group).exists()
    finally:
        held.close()
    worker.join(300)
    store = tiny["results"] / "pair" / "smoke" / "results.csv"
    assert {r["method"] for r in read_store(store)} == {"BC s7", "BC s8"}


def test_the_store_outlives_its_work_directory(tiny):
    """results/ carried to a fresh machine (no run directories, no data): nothing is trained or
    collected again and no row is lost; a group whose grid changed is not taken for the old one."""
    import shutil

    import poil.reproduce.runner as runner

    args = {k: str(v) for k, v in tiny.items()}
    store = reproduce("tiny", "smoke", progress=False, **args)
    rows = read_store(store)
    prov = json.loads((store.parent / "provenance.json").read_text())
    shutil.rmtree(tiny["work"])
    shutil.rmtree(tiny["data_root"])

    def no_training(*args, **kwargs):
        raise AssertionError("a group the store holds was trained again")

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(runner, "run_group", no_training)
        again = read_store(reproduce("tiny", "smoke", progress=False, **args))
    assert again == rows
    assert json.loads((store.parent / "provenance.json").read_text())["groups"] == prov["groups"]
    assert not tiny["data_root"].exists()  # finished groups' data is not collected again

    # The store's rows of a group stand for the group trained with its grid then.
    moved = {k: {**g, "run_dir": g["run_dir"] + "-other"} for k, g in prov["groups"].items()}
    prov_path = store.parent / "provenance.json"
    prov_path.write_text(json.dumps({**prov, "groups": moved}))
    trained = []
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(runner, "run_group", lambda group, *a, **k: trained.append(group.key) or 0.0)
        reproduce("tiny", "smoke", progress=False, **args)
    assert len(trained) == 2


def test_a_group_another_experiments_store_holds_is_not_trained_again(tiny, monkeypatch):
    """table1_heads' Gaussian cells are Table 1's groups: with the run directories gone, their
    rows come from Table 1's store, relabelled, and nothing trains; under other scale settings
    the other store's rows stand for other runs and the group trains."""
    import poil.reproduce.runner as runner

    heads = tuple(
        ex.Cell(
            "tiny_heads",
            ex.with_head(c.method, "gauss"),
            c.algo,
            c.task,
            c.data,
            traj=c.traj,
            hparams=c.hparams,
        )
        for c in ex.get_experiment("tiny").cells
        if not c.missing
    )
    monkeypatch.setitem(
        ex.EXPERIMENTS, "tiny_heads", ex.Experiment("tiny_heads", "-", "tiny heads", heads)
    )
    args = {k: str(v) for k, v in tiny.items()}
    rows = read_store(reproduce("tiny", "smoke", progress=False, **args))
    shutil.rmtree(tiny["work"])
    from poil.reproduce.status import experiment_status

    # Status counts the groups another experiment's store holds as done before adoption.
    states = experiment_status("tiny_heads", "smoke", tiny["work"], tiny["results"])
    assert [s.state for s in states] == ["done"] * len(states) and states

    def no_training(*args, **kwargs):
        raise AssertionError("a group another experiment's store holds was trained again")

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(runner, "run_group", no_training)
        store = reproduce("tiny_heads", "smoke", progress=False, **args)
        again = read_store(store)  # and from its own store the second time
        assert read_store(reproduce("tiny_heads", "smoke", progress=False, **args)) == again
    relabelled = [
        {**r, "experiment": "tiny_heads", "method": f"{r['method']} · gauss"} for r in rows
    ]
    assert sorted(again, key=row_key) == sorted(relabelled, key=row_key)
    prov = json.loads((store.parent / "provenance.json").read_text())
    assert {g["adopted_from"] for g in prov["groups"].values()} == {"tiny/smoke"}

    shutil.rmtree(store.parent)
    monkeypatch.setitem(ex.SCALES, "smoke", ex.Scale("smoke", 60, 2, 20, 20, 20, 1, max_demos=1))
    trained = []
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(runner, "run_group", lambda group, *a, **k: trained.append(group.key) or 0.0)
        reproduce("tiny_heads", "smoke", progress=False, **args)
    assert len(trained) == 2


def test_a_kept_groups_provenance_takes_todays_form(tiny, monkeypatch):
    """A store written by older code named only the reference scores' source; rebuilt after
    its run directories are gone, its entries hold the task's min, max and source, and its
    rows are kept."""
    import poil.reproduce.runner as runner
    from poil.envs.tasks import get_task

    args = {k: str(v) for k, v in tiny.items()}
    store = reproduce("tiny", "smoke", progress=False, **args)
    rows = read_store(store)
    prov_path = store.parent / "provenance.json"
    prov = json.loads(prov_path.read_text())
    for entry in prov["groups"].values():
        entry["reference_scores"] = "D4RL reference scores"
    prov_path.write_text(json.dumps(prov))
    shutil.rmtree(tiny["work"])
    monkeypatch.setattr(runner, "run_group", lambda *a, **k: pytest.fail("trained again"))
    assert read_store(reproduce("tiny", "smoke", progress=False, **args)) == rows
    groups = json.loads(prov_path.read_text())["groups"]
    task = get_task(ex.get_experiment("tiny").cells[0].task)
    assert groups and all(g["reference_scores"] == task.reference_scores for g in groups.values())
