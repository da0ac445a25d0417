"""poil reproduce: matrix expansion, grouping into members, resume without lost or duplicated
rows, table rendering against a hand-made store."""

import csv
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from poil import embedded
from poil.reproduce import experiments as ex
from poil.reproduce.render import render
from poil.reproduce.runner import reproduce, train_config
from poil.reproduce.store import COLUMNS, read_store, write_store
from poil.reproduce.work import group_dir
from poil.train.run import train
from store_rows import store_row


def test_the_paper_matrices():
    t1 = ex.get_experiment("table1")
    assert len(t1.cells) == 3 * 3 * 6  # tasks x trajectories x methods
    assert {c.method for c in t1.cells} == {
        "BC",
        "IQ-Learn",
        "MCNN",
        "O-DICE",
        "POIL λ=1",
        "POIL λ=0",
    }
    assert all(dict(c.hparams).get("beta") == 0.2 for c in t1.cells if c.algo == "poil")
    t2 = ex.get_experiment("table2")
    assert all(c.demos == 5000 and c.data.actions == "sample" for c in t2.cells)
    assert all(dict(c.hparams)["beta"] == 1.0 for c in t2.cells if c.algo == "poil")
    # the detach column (beyond the paper) is a group of its own: POIL λ=1 and λ=0 keep theirs
    t2_groups = {g.key: g for g in ex.groups(t2.cells) if g.cells[0].task == "pen"}
    assert len(t2_groups) == 6
    assert sorted(len(g.cells) for g in t2_groups.values()) == [1, 1, 1, 1, 1, 2]
    fig2 = ex.get_experiment("fig2")
    assert len(fig2.cells) == 3 * 5 * 7
    with pytest.raises(ex.UnknownExperimentError, match="table1"):
        ex.get_experiment("table9")


def test_beyond_the_paper_matrices_share_the_papers_runs():
    from poil.reproduce.paper import paper_lookup

    t3 = ex.get_experiment("table3")
    columns = {c.method for c in t3.cells}
    assert {"BC · gauss", "BC · tanh", "POIL detach · tanh"} <= columns and len(columns) == 12
    assert {ex.paper_method(c) for c in columns} >= {"BC", "POIL", "POIL w/o both"}
    assert ("door", "demos5000", ex.paper_method("POIL · tanh")) in paper_lookup("table3")
    dirs = {
        name: {str(group_dir(Path("w"), "full", g)) for g in ex.groups(e.cells)}
        for name, e in ex.EXPERIMENTS.items()
    }
    t1 = ex.groups(ex.get_experiment("table1").cells)
    bc_poil = {
        str(group_dir(Path("w"), "full", g)) for g in t1 if g.cells[0].algo in ("bc", "poil")
    }
    assert len(bc_poil) == 18
    assert bc_poil <= dirs["table1_heads"] and bc_poil <= dirs["table1_prefs"]
    assert len(dirs["table1_heads"] - dirs["table1"]) == 18  # the tanh groups are new
    # The preference losses under H1ε: each on the tanh head with H1ε's clamp, each sampled
    # negative detached as POIL's is; traj 1's BC and POIL are the readings study's groups.
    prefs = ex.get_experiment("table1_prefs_reading")
    assert len(ex.groups(prefs.cells)) == 72 and len(dirs["table1_prefs_reading"]) == 72
    assert len(dirs["table1_prefs_reading"] & dirs["readings"]) == 6
    by_algo = {c.algo: c for c in prefs.cells}
    assert set(by_algo) == {"bc", "poil", "simpo", "slic_hf", "rrhf", "orpo", "dpo", "bc_ent"}
    assert all(c.head == "tanh" and dict(c.options)["tanh_eps"] == 1e-3 for c in prefs.cells)
    assert {a for a, c in by_algo.items() if dict(c.options).get("negative_grad") == "detach"} == {
        "poil",
        "simpo",
        "slic_hf",
        "rrhf",
        "orpo",
        "dpo",
    }
    assert dict(by_algo["dpo"].hparams) == {"beta": 0.2}
    # Figure 2's traj-1 POIL group has another grid than Table 1's: never the same directory.
    assert not dirs["fig2"] & dirs["table1"]
    tqc = ex.get_experiment("table1_tqc")
    assert {c.data.expert for c in tqc.cells} == {"mujoco/halfcheetah.npz", "mujoco/walker2d.npz"}
    assert tqc.paper_numbers is None


def test_cells_group_into_members():
    # Figure 2: the whole beta x lambda grid of a task is one program.
    g = ex.groups(ex.get_experiment("fig2").cells)
    assert len(g) == 3 and all(len(x.cells) == 35 for x in g)
    assert g[0].grid == {
        "beta": (0.1, 0.2, 0.5, 0.8, 1.0),
        "lam": (0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 3.0),
    }
    # Its full-scale twin under the reading trains one program per beta (a 105-member program
    # takes longer than a sitting keeps its checkpoint): same cells, parts that name their beta.
    parts = ex.groups(ex.get_experiment("fig2_reading").cells)
    assert len(parts) == 15 and all(len(x.cells) == 7 for x in parts)
    assert [x.grid["beta"] for x in parts[:5]] == [(b,) for b in (0.1, 0.2, 0.5, 0.8, 1.0)]
    assert all(len(x.grid["lam"]) == 7 for x in parts)
    assert '"part beta=0.5"' in parts[2].key and len({x.key for x in parts}) == 15
    # Table 1: POIL lambda 0 and 1 share a program; different options or heads never do.
    t1 = ex.groups(ex.get_experiment("table1").cells)
    assert len(t1) == 3 * 3 * 5
    t3 = ex.groups(ex.get_experiment("table3").cells)
    assert all(len(x.cells) == 1 for x in t3)
    # Settings that are not a product train separately (no member nobody asked for).
    data = ex.MUJOCO["hopper"]
    cells = [
        ex.Cell("x", "a", "poil", "hopper", data, traj=1, hparams=ex.hp_items(beta=0.1, lam=0.0)),
        ex.Cell("x", "b", "poil", "hopper", data, traj=1, hparams=ex.hp_items(beta=0.2, lam=1.0)),
    ]
    assert [len(x.cells) for x in ex.groups(cells)] == [1, 1]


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


def test_missing_algorithms_are_reported_not_skipped():
    data = ex.MUJOCO["hopper"]
    cells = (ex.Cell("x", "DMIL", "dmil", "hopper", data, traj=1),)
    assert cells[0].missing and ex.groups(cells) == []


@pytest.fixture
def tiny(monkeypatch, tmp_path):
    """A two-group experiment on the embedded Hopper expert standing in for ../shared."""
    experts = tmp_path / "experts" / "mujoco"
    experts.mkdir(parents=True)
    shutil.copy(embedded.expert_path("hopper"), experts / "hopper.npz")
    data = ex.DataSpec("mujoco/hopper.npz", "hopper", 1, "mean")
    lam1, lam0 = ex.hp_items(beta=0.2, lam=1.0), ex.hp_items(beta=0.2, lam=0.0)
    cells = (
        ex.Cell("tiny", "BC", "bc", "hopper", data, traj=1),
        ex.Cell("tiny", "POIL λ=1", "poil", "hopper", data, traj=1, hparams=lam1),
        ex.Cell("tiny", "POIL λ=0", "poil", "hopper", data, traj=1, hparams=lam0),
        ex.Cell("tiny", "DMIL", "dmil", "hopper", data, traj=1),
    )
    monkeypatch.setitem(ex.EXPERIMENTS, "tiny", ex.Experiment("tiny", "-", "tiny", cells))
    monkeypatch.setitem(ex.SCALES, "smoke", ex.Scale("smoke", 40, 2, 20, 20, 20, 1, max_demos=1))
    return {
        "experts": tmp_path / "experts",
        "work": tmp_path / "work",
        "results": tmp_path / "results",
        "data_root": tmp_path / "minari",
    }


def _key(r):
    return (r["method"], r["seed"], r["step"], r["metric"])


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
    keys = [_key(r) for r in rows]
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
    assert sorted((_key(r), r["value"]) for r in rows) == sorted(
        (_key(r), r["value"]) for r in reference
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
    assert [_key(r) for r in again] == keys and [r["value"] for r in again] == [
        r["value"] for r in rows
    ]
    markdown, _ = render("tiny", "smoke", tiny["results"])
    assert "missing" in markdown and "Scale **smoke**" in markdown
    prov = json.loads((tiny["results"] / "tiny" / "smoke" / "provenance.json").read_text())
    assert len(prov["groups"]) == 2 and all(g["poil_commit"] for g in prov["groups"].values())


def test_table_rendering_against_a_hand_made_store(tmp_path):
    rows = []
    for method, values in (
        ("BC", (1000.0, 1200.0)),
        ("POIL λ=0", (3000.0, 3400.0)),
        ("MCNN", (2000.0, 2000.0)),
    ):
        for seed, v in enumerate(values):
            rows.append(store_row(method=method, seed=seed, value=v))
    write_store(tmp_path / "table1" / "full" / "results.csv", rows)
    markdown, text = render("table1", "full", tmp_path)
    line = next(x for x in markdown.splitlines() if x.startswith("| hopper | traj1 |"))
    assert "**3200.0 ± 200.0**<br>paper 3501.7 ± 469.4" in line  # best, bold, paper beside
    assert "<u>2000.0 ± 0.0</u>" in line  # second, underlined
    assert "1100.0 ± 100.0<br>paper 1548.3 ± 108.7" in line
    assert "not run" in line  # IQ-Learn, O-DICE, POIL λ=1 have no rows
    distance = next(x for x in markdown.splitlines() if x.startswith("Distance to the paper"))
    assert "BC 0.29 (1)" in distance  # |1100 - 1548.3| / 1548.3, columns without rows left out
    assert "POIL λ=1" not in distance
    table = list(csv.DictReader(text.splitlines()))
    bc = next(
        r for r in table if r["task"] == "hopper" and r["row"] == "traj1" and r["column"] == "BC"
    )
    assert float(bc["mean"]) == 1100.0 and float(bc["paper_mean"]) == 1548.32
    assert list(rows[0]) == list(COLUMNS)


def test_a_reduced_table_states_its_own_steps_only(tmp_path):
    # The scale line gives the steps; a title naming the paper's 100k would contradict it.
    for name in ex.EXPERIMENTS:
        assert "steps" not in ex.get_experiment(name).title, name
    rows = [
        {
            "experiment": "table1",
            "scale": "reduced",
            "method": "BC",
            "task": "hopper",
            "dataset": "d",
            "selection": "traj1",
            "seed": 0,
            "hparams": "{}",
            "step": 20000,
            "metric": "last10_return",
            "value": 1000.0,
        }
    ]
    write_store(tmp_path / "table1" / "reduced" / "results.csv", rows)
    markdown, _ = render("table1", "reduced", tmp_path)
    assert "20000 steps" in markdown and "100k" not in markdown and "100000" not in markdown


def test_iqm_bootstrap_and_probability_of_improvement():
    from poil.reproduce.aggregate import iqm, probability_of_improvement, stratified_bootstrap_ci

    # 8 scores: the middle 50% are 3, 4, 5, 6 -> 4.5 (the outliers do not move it)
    assert iqm(np.array([-1000.0, 2, 3, 4, 5, 6, 7, 1000.0])) == 4.5
    point, lo, hi = stratified_bootstrap_ci([np.array([1.0, 2, 3]), np.array([10.0, 11, 12])])
    assert lo <= point <= hi and lo < hi
    assert stratified_bootstrap_ci([np.array([5.0, 5.0])])[1:] == (5.0, 5.0)
    x, y = (
        [np.array([3.0, 4.0]), np.array([1.0, 1.0])],
        [np.array([1.0, 2.0]), np.array([1.0, 2.0])],
    )
    # task 1: X always better (1.0); task 2: ties with 1, worse than 2 -> (0.5 + 0) / 2 = 0.25
    assert probability_of_improvement(x, y) == pytest.approx((1.0 + 0.25) / 2)


def _scores(method: str, task: str, values: list[float]) -> list[dict]:
    """Store rows of one method's last-10 normalised scores on one task slice."""
    return [
        {
            "metric": "last10_score",
            "method": method,
            "task": task,
            "selection": "traj=1",
            "value": v,
        }
        for v in values
    ]


def test_aggregates_compare_methods_on_the_slices_all_of_them_have():
    from poil.reproduce.aggregate import aggregates

    partial = _scores("POIL", "a", [10, 10]) + _scores("POIL", "b", [90, 90])
    partial += _scores("BC", "a", [5, 5])
    agg = aggregates(partial, "POIL")
    assert agg["slices"] == [("a", "traj=1")] and agg["all_slices"] == 2
    assert agg["methods"]["POIL"]["iqm"] == 10.0  # not 50: task b has no BC to compare with
    assert agg["methods"]["BC"]["p_reference_better"] == 1.0
    assert aggregates(partial + _scores("MCNN", "b", [1]), "POIL")["methods"] == {}


def test_pairwise_compares_each_method_with_the_reference_on_the_slices_they_share():
    from poil.reproduce.aggregate import pairwise
    from poil.reproduce.render import pairwise_lines

    store = _scores("POIL", "a", [10, 10]) + _scores("POIL", "b", [90, 90])
    store += _scores("BC", "a", [5, 5]) + _scores("BC", "b", [95, 95]) + _scores("MCNN", "b", [1])
    pairs = pairwise(store, "POIL")
    assert set(pairs) == {"BC", "MCNN"}  # no row for the reference itself
    assert pairs["BC"]["slices"] == [("a", "traj=1"), ("b", "traj=1")]
    assert pairs["BC"]["p_reference_better"] == 0.5  # wins on a, loses on b
    assert pairs["MCNN"]["slices"] == [("b", "traj=1")]
    assert pairs["MCNN"]["reference_iqm"][0] == 90.0  # POIL over b only, not over a and b
    assert pairs["MCNN"]["p_reference_better"] == 1.0
    line = "| MCNN | 1 | 1.0 [1.0, 1.0] | 90.0 [90.0, 90.0] | 1.00 |"
    assert line in pairwise_lines("POIL", store)
    assert pairwise(_scores("BC", "a", [1]), "POIL") == {}


def test_head_to_head_pairs_compare_on_the_slices_both_have():
    from poil.reproduce.experiments import get_experiment, head_comparisons
    from poil.reproduce.render import comparison_lines

    pairs = head_comparisons(("POIL",), "BC")
    assert pairs == (
        ("POIL · gauss", "BC · gauss"),
        ("POIL · tanh", "BC · tanh"),
        ("BC · tanh", "BC · gauss"),
        ("POIL · tanh", "POIL · gauss"),
    )
    store = _scores("POIL · gauss", "a", [10, 10]) + _scores("BC · gauss", "a", [5, 5])
    store += _scores("POIL · tanh", "b", [1, 3]) + _scores("BC · tanh", "b", [2, 2])
    lines = comparison_lines(pairs, store)
    assert "| POIL · gauss | BC · gauss | 1 | 10.0 [10.0, 10.0] | 5.0 [5.0, 5.0] | 1.00 |" in lines
    assert "| POIL · tanh | BC · tanh | 1 | 2.0 [1.0, 3.0] | 2.0 [2.0, 2.0] | 0.50 |" in lines
    assert "| BC · tanh | BC · gauss | 0 | — | — | — |" in lines  # no slice in common yet
    # Every pair an experiment asks for names two of its columns.
    for name in ("table1_heads", "table3"):
        exp = get_experiment(name)
        columns = {c.method for c in exp.cells}
        assert exp.comparisons and {m for pair in exp.comparisons for m in pair} <= columns


def _store(results: Path, experiment: str, scale: str, scores: list[dict], dataset="d") -> None:
    rows = [
        {
            "experiment": experiment,
            "scale": scale,
            "dataset": dataset,
            "seed": i,
            "hparams": "{}",
            "step": 100000,
            **r,
        }
        for i, r in enumerate(scores)
    ]
    write_store(results / experiment / scale / "results.csv", rows)


def test_cells_that_are_one_run_at_smoke_say_so_and_count_once(tmp_path, capsys):
    """At smoke, Table 4's six demonstration counts train on the same 3 demonstrations: the
    table marks five rows as that run (none bolded), a comparison counts one slice, and
    ``--tasks`` shows a part without rewriting the store's table."""
    from poil.cli import main
    from poil.reproduce.compare_stores import compare_stores
    from poil.reproduce.render import render

    rows = []
    for task in ("door", "pen"):
        for n in (100, 500, 1000, 2000, 4000, 5000):
            for method, v in (("POIL", 60.0), ("MCNN+MLP", 40.0)):
                for metric in ("last10_return", "last10_score"):
                    rows += [
                        {
                            "metric": metric,
                            "method": method,
                            "task": task,
                            "selection": f"demos{n}",
                            "value": v + s,
                        }
                        for s in (0, 1)
                    ]
    _store(tmp_path, "table4", "smoke", rows)
    table = render("table4", "smoke", tmp_path)[0].splitlines()
    door = [line for line in table if line.startswith("| door |")]
    assert (
        door[0].startswith("| door | demos100 | <u>40.5 ± 0.5</u>") and "**60.5 ± 0.5**" in door[0]
    )
    for line, n in zip(door[1:], (500, 1000, 2000, 4000, 5000), strict=True):
        assert line.startswith(f"| door | demos{n} (the same run as demos100: demos3 at smoke) |")
        assert "**" not in line and "<u>" not in line
    (entry,) = compare_stores("table4:smoke:POIL", ["table4:smoke:MCNN+MLP"], tmp_path)
    assert entry["slices"] == [("door", "demos3"), ("pen", "demos3")]  # not 12
    # A part of the store: printed, the store's own table.md not rewritten.
    main(["table", "table4", "--scale", "smoke", "--results", str(tmp_path), "--tasks", "pen"])
    printed = capsys.readouterr().out
    assert "| pen | demos100 |" in printed and "| door |" not in printed
    assert not (tmp_path / "table4" / "smoke" / "table.md").exists()


def test_compare_crosses_stores_without_pooling_a_method_name_they_share(tmp_path, capsys):
    from poil.cli import main
    from poil.reproduce.compare_stores import compare_lines, compare_stores

    # table1:full has BC on slices a and b; table1_reading:full has its own "BC" (other
    # numbers: must not pool with table1's) and the POIL compared, on slice a only.
    _store(tmp_path, "table1", "full", _scores("BC", "a", [20, 20]) + _scores("BC", "b", [99]))
    mine = _scores("POIL λ=0 · H1", "a", [30, 40]) + _scores("BC", "a", [50, 50])
    _store(tmp_path, "table1_reading", "full", mine, dataset="e")
    a = "table1_reading:full:POIL λ=0 · H1"
    entries = compare_stores(a, ["table1:full:BC", "table1_reading:full"], tmp_path)
    assert [e["b"] for e in entries] == ["table1:full:BC", "table1_reading:full:BC"]  # A not in
    own, other = entries
    assert own["slices"] == [("a", "traj=1")] and own["p_a_better"] == 1.0
    assert own["b_iqm"][0] == 20.0  # table1's BC over slice a alone, not with 99 from b
    assert other["p_a_better"] == 0.0 and other["b_iqm"][0] == 50.0  # not pooled with 20
    assert own["datasets_differ"] == [("a", "traj=1")]  # e against d: said, not hidden
    lines = compare_lines(entries)
    assert "| table1:full:BC | 1 | 35.0 [30.0, 40.0] | 20.0 [20.0, 20.0] | 1.00 |" in lines
    assert any(x.startswith("Note: table1:full:BC read other datasets") for x in lines)
    figure = tmp_path / "figures" / "a_vs_bc.png"
    main(
        [
            "compare",
            a,
            "table1:full:BC",
            "--results",
            str(tmp_path),
            "--json",
            "--plot",
            str(figure),
        ]
    )
    assert json.loads(capsys.readouterr().out)[0]["p_a_better"] == 1.0
    assert figure.stat().st_size > 0 and figure.with_suffix(".svg").is_file()
    for bad, message in (
        (["table1_reading:full", "table1:full"], "is not EXPERIMENT:SCALE:METHOD"),
        ([a, "table1:huge"], "scale 'huge'"),
        ([a, "nope:full"], "unknown experiment 'nope'"),
        ([a, "table2:full"], "no results store"),
        ([a, "table1:full:POIL"], "has no method 'POIL': it has ['BC']"),
        ([a], "name at least one method"),
    ):
        with pytest.raises(SystemExit):
            main(["compare", *bad, "--results", str(tmp_path)])
        out, err = capsys.readouterr()
        assert out == "" and message in err, (bad, err)


def test_the_learning_curves_legend_keeps_inside_the_figure():
    from poil.reproduce.plot import legend_columns

    long = [f"POIL w/o stochastic, μ detached · H1ε {i}" for i in range(7)]  # 40 characters
    assert legend_columns(long, 8.4) == 3  # two panels: three long names a row, not six
    assert legend_columns(long, 2.0) == 1
    assert legend_columns(["BC"] * 9, 12.6) == 6  # short names: six a row at most
    assert legend_columns(["BC", "MCNN"], 12.6) == 2


def test_plots_are_written(tmp_path):
    from poil.reproduce.plot import write_plots

    rows = []
    for method, base in (("BC", 1000.0), ("POIL λ=0", 3000.0)):
        for seed in range(2):
            for step in (100, 200):
                for metric, v in (("return", base + step), ("score", (base + step) / 35)):
                    row = store_row(scale="smoke", method=method, seed=seed, step=step)
                    rows.append({**row, "metric": metric, "value": v + seed})
            rows.append({**rows[-1], "metric": "last10_score", "step": 200})
    write_store(tmp_path / "table1" / "smoke" / "results.csv", rows)
    paths = write_plots("table1", "smoke", tmp_path)
    names = sorted(p.name for p in paths)
    assert names == sorted(
        f"{n}.{s}" for n in ("learning_curves", "aggregates") for s in ("png", "svg")
    )
    assert all(p.stat().st_size > 1000 for p in paths)
    first = {p: p.read_bytes() for p in paths}
    write_plots("table1", "smoke", tmp_path)  # unchanged results: unchanged files
    assert {p: p.read_bytes() for p in paths} == first


def test_figure2_is_drawn_from_the_grid(tmp_path, monkeypatch):
    from poil import plotting
    from poil.reproduce.plot import write_plots

    drawn = {}
    save = plotting.save

    def keep(fig, path, *args, **kwargs):
        drawn[Path(path).name] = fig
        return save(fig, path, *args, **kwargs)

    monkeypatch.setattr(plotting, "save", keep)

    rows = [
        {
            "experiment": "fig2",
            "scale": "smoke",
            "method": f"β={b:g} λ={lam:g}",
            "task": "hopper",
            "dataset": "d",
            "selection": "traj1",
            "seed": seed,
            "step": 200,
            "hparams": json.dumps({"beta": b, "lam": lam}),
            "metric": metric,
            "value": 1000.0 * lam + 10 * seed + b,
        }
        for b in (0.2, 1.0)
        for lam in (0.0, 1.0)
        for seed in range(2)
        for metric in ("return", "last10_return")
    ]
    write_store(tmp_path / "fig2" / "smoke" / "results.csv", rows)
    names = {p.name for p in write_plots("fig2", "smoke", tmp_path)}
    assert {"figure2.png", "figure2.svg"} <= names
    # one line per β over λ at its seeds' mean (value = 1000 λ + 10 seed + β), each with a band
    (ax,) = drawn["figure2"].axes
    lines = {line.get_label(): line for line in ax.get_lines()}
    assert sorted(lines) == ["β=0.2", "β=1"]
    for beta in (0.2, 1.0):
        line = lines[f"β={beta:g}"]
        assert list(line.get_xdata()) == [0.0, 1.0]
        assert list(line.get_ydata()) == pytest.approx([5 + beta, 1005 + beta])
    assert len(ax.collections) == 2  # the bands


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
    assert sorted(_key(r) for r in rows) == sorted(_key(r) for r in local)
    by_key = {_key(r): r["value"] for r in local}
    assert all(by_key[_key(r)] == r["value"] for r in rows)  # same seeds, same numbers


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


def test_data_a_kill_cut_off_is_collected_again(tiny):
    from poil.reproduce.data import collected, ensure_data

    cell = ex.get_experiment("tiny").cells[0]
    sc = ex.SCALES["smoke"]
    target = Path(ensure_data(cell, sc, tiny["experts"], tiny["data_root"]))
    assert collected(target, 1)
    meta_path = target / "data" / "metadata.json"
    meta = json.loads(meta_path.read_text())
    del meta["poil"]  # as a kill between the episodes and the final metadata leaves it
    meta_path.write_text(json.dumps(meta))
    assert not collected(target, 1)
    assert Path(ensure_data(cell, sc, tiny["experts"], tiny["data_root"])) == target
    assert collected(target, 1)


def test_experts_come_from_the_flag_else_poil_experts_and_only_data_to_collect_needs_them(
    tiny, monkeypatch, capsys
):
    from poil.data.dataset import DataError
    from poil.data.expert_files import experts_folder
    from poil.reproduce.data import ensure_data, scaled_dataset_id

    cell = ex.get_experiment("tiny").cells[0]
    sc = ex.SCALES["smoke"]
    monkeypatch.delenv("POIL_EXPERTS", raising=False)
    with pytest.raises(DataError) as raised:
        reproduce(
            "tiny",
            "smoke",
            progress=False,
            work=str(tiny["work"]),
            results=str(tiny["results"]),
            data_root=str(tiny["data_root"]),
        )
    assert str(raised.value) == (
        f"collecting {scaled_dataset_id(cell, sc)} for hopper: no folder of expert weights "
        "(pass --experts DIR or set POIL_EXPERTS=DIR; neither is set)"
    )
    assert not (tiny["data_root"] / scaled_dataset_id(cell, sc)).exists()
    # From the environment variable; then, the data collected, no experts at all.
    monkeypatch.setenv("POIL_EXPERTS", str(tiny["experts"]))
    target = ensure_data(cell, sc, experts_folder(None), tiny["data_root"])
    monkeypatch.delenv("POIL_EXPERTS")
    assert ensure_data(cell, sc, experts_folder(None), tiny["data_root"]) == target


def _hold_data_lock(dataset_dir: Path):
    """Hold the lock a process collecting ``dataset_dir`` holds."""
    from poil.io import try_lock
    from poil.reproduce.data import data_lock_path

    held = try_lock(data_lock_path(dataset_dir))
    assert held is not None
    return held


def _two_datasets(monkeypatch):
    """Two BC cells on Hopper whose datasets differ (collection seeds 7 and 8)."""
    busy, free = (
        ex.Cell(
            "pair",
            f"BC s{s}",
            "bc",
            "hopper",
            ex.DataSpec("mujoco/hopper.npz", "hopper", 1, "mean", s),
            traj=1,
        )
        for s in (7, 8)
    )
    monkeypatch.setitem(ex.EXPERIMENTS, "pair", ex.Experiment("pair", "-", "pair", (busy, free)))
    return busy, free


def _wait_for(condition, worker, seconds: float = 120.0) -> None:
    for _ in range(int(seconds * 10)):
        if condition() or not worker.is_alive():
            return
        worker.join(0.1)


def test_processes_of_one_queue_collect_different_datasets_at_once(tiny, monkeypatch):
    import threading

    from poil.reproduce.data import collect_all, collected, ensure_data

    sc = ex.SCALES["smoke"]
    busy, free = _two_datasets(monkeypatch)
    root = tiny["data_root"]
    busy_dir, free_dir = (root / c.data.dataset_id for c in (busy, free))
    held = _hold_data_lock(busy_dir)  # another process of the queue is collecting it
    try:
        assert ensure_data(busy, sc, tiny["experts"], root, wait=False) is None
        found: list[list[str]] = []
        worker = threading.Thread(
            target=lambda: found.append(collect_all([busy, free], sc, tiny["experts"], root))
        )
        worker.start()
        _wait_for(lambda: collected(free_dir, 1), worker)
        # The free dataset is collected while the busy one is waited for.
        assert collected(free_dir, 1) and worker.is_alive() and not busy_dir.exists()
    finally:
        held.close()
    worker.join(120)
    assert found == [[str(busy_dir), str(free_dir)]]
    assert collected(busy_dir, 1)


def test_a_group_whose_data_is_being_collected_runs_after_the_others(tiny, monkeypatch):
    import threading

    busy, free = _two_datasets(monkeypatch)
    busy_group, free_group = ex.groups((busy, free))
    args = {k: str(v) for k, v in tiny.items()}
    held = _hold_data_lock(tiny["data_root"] / busy.data.dataset_id)
    try:
        worker = threading.Thread(target=lambda: reproduce("pair", "smoke", progress=False, **args))
        worker.start()
        free_summary = group_dir(tiny["work"], "smoke", free_group) / "summary.json"
        _wait_for(free_summary.exists, worker)
        # The second group trained while the first one's data was another process's to make.
        assert free_summary.exists() and worker.is_alive()
        assert not group_dir(tiny["work"], "smoke", busy_group).exists()
    finally:
        held.close()
    worker.join(300)
    store = tiny["results"] / "pair" / "smoke" / "results.csv"
    assert {r["method"] for r in read_store(store)} == {"BC s7", "BC s8"}


def test_learning_curve_panels_sort_numbers_as_numbers():
    from poil.reproduce.plot import _natural_key

    keys = [("pen", "demos1000"), ("door", "demos500"), ("door", "demos1000"), ("door", "demos100")]
    assert sorted(keys, key=_natural_key) == [
        ("door", "demos100"),
        ("door", "demos500"),
        ("door", "demos1000"),
        ("pen", "demos1000"),
    ]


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
    assert sorted(again, key=_key) == sorted(relabelled, key=_key)
    prov = json.loads((store.parent / "provenance.json").read_text())
    assert {g["adopted_from"] for g in prov["groups"].values()} == {"tiny/smoke"}

    shutil.rmtree(store.parent)
    monkeypatch.setitem(ex.SCALES, "smoke", ex.Scale("smoke", 60, 2, 20, 20, 20, 1, max_demos=1))
    trained = []
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(runner, "run_group", lambda group, *a, **k: trained.append(group.key) or 0.0)
        reproduce("tiny_heads", "smoke", progress=False, **args)
    assert len(trained) == 2


def test_learning_curve_panels_follow_the_tables_rows():
    from poil.reproduce.plot import panel_order

    table2 = ex.get_experiment("table2")
    tasks = [task for task, _ in panel_order(table2, {(c.task, c.selection) for c in table2.cells})]
    assert tasks == list(dict.fromkeys(c.task for c in table2.cells))
    assert tasks[:2] == ["pen", "hammer"]  # the paper's order, not the alphabet's
    # A panel no cell names goes last.
    assert panel_order(table2, [("zzz", "x"), ("door", "demos5000")])[0] == ("door", "demos5000")


def test_a_store_row_names_one_group():
    """The store keeps a vanished group's rows by (method, task, dataset, selection): in every
    preset each of those belongs to one group."""
    for exp in ex.EXPERIMENTS.values():
        owner = {}
        for group in ex.groups(exp.cells):
            for c in group.cells:
                key = (c.method, c.task, c.data.dataset_id, c.selection)
                assert owner.setdefault(key, group.key) == group.key, (exp.name, key)


def test_status_reports_each_group_without_touching_the_runs(tiny, capsys):
    from dataclasses import replace

    from poil.reproduce.data import ensure_data
    from poil.reproduce.status import (
        estimate_rates,
        experiment_status,
        member_step_rates,
        queue_line,
        remaining_core_s,
        render_status,
    )

    args = {k: str(v) for k, v in tiny.items()}
    bc, poil = ex.groups(ex.get_experiment("tiny").cells)
    sc = ex.SCALES["smoke"]
    run_dir = group_dir(tiny["work"], "smoke", bc)
    dataset = ensure_data(bc.cells[0], sc, tiny["experts"], tiny["data_root"])
    train(train_config(bc, sc, dataset), run_dir, progress=False, stop_after=20)
    before = sorted((p.name, p.stat().st_mtime_ns) for p in run_dir.iterdir())

    started = experiment_status("tiny", "smoke", tiny["work"], tiny["results"])
    assert [(s.state, s.step, s.total, s.members) for s in started] == [
        ("started", 20, 40, 2),
        ("queued", 0, 40, 4),  # POIL's two λ × two seeds
    ]
    assert started[0].core_s > 0 and started[0].idle_s >= 0
    assert remaining_core_s(started, member_step_rates(started)) == (0.0, 2)  # nothing measured
    text = render_status("tiny", "smoke", started)
    assert "0 of 2 groups done" in text and "Not implemented: DMIL (dmil)" in text
    assert "no estimate of the time left" in text
    assert sorted((p.name, p.stat().st_mtime_ns) for p in run_dir.iterdir()) == before

    reproduce("tiny", "smoke", progress=False, only_methods=("BC",), **args)
    done = experiment_status("tiny", "smoke", tiny["work"], tiny["results"])
    assert [s.state for s in done] == ["done", "queued"]
    rates = member_step_rates(done)
    assert rates[("bc", "hopper")] == pytest.approx(done[0].core_s / (2 * 40))
    assert rates[("bc", "hopper", 2)] == rates[("bc", "hopper")]  # one width measured
    # A width measured only at another scale lends its rate; one measured here does not.
    wide = replace(done[0], members=8, core_s=done[0].core_s)
    lent = estimate_rates([], [wide])
    assert lent == {("bc", "hopper", 8): pytest.approx(done[0].core_s / (8 * 40))}
    assert estimate_rates([done[0]], [done[0]]) == rates
    # A group of a measured width goes by that width's rate before its task's.
    queued = replace(done[0], state="queued", step=0)
    by_width = {("bc", "hopper", 2): 1.0, ("bc", "hopper"): 9.0}
    assert remaining_core_s([queued], by_width) == (80.0, 0)
    hour = {("bc", "hopper", 2): 3600.0 / 80}  # the queued group's 80 member-steps: one hour
    twice = queue_line([("smoke", [queued], hour), ("smoke", [queued], hour)])
    assert (
        twice
        == "All 2 experiments: 1 groups left (shared ones counted once); about 1.0 core-hours left."
    )
    assert "2 groups left" in queue_line([("smoke", [queued], hour), ("full", [queued], hour)])
    assert queue_line([("smoke", [done[0]], hour)]).endswith(
        "0 groups left (shared ones counted once); nothing left."
    )
    assert remaining_core_s(done, rates) == (0.0, 1)  # no POIL group measured yet
    assert member_step_rates(done + done) == rates  # a group two experiments share counts once
    # A BC group half-way would need half the measured BC time per member-step.
    halfway = replace(done[0], state="started", step=20)
    assert remaining_core_s([done[0], halfway], rates) == (pytest.approx(done[0].core_s / 2), 0)
    assert "core-hours left (from finished" in render_status("tiny", "smoke", [done[0], halfway])
    assert "1 of 1 groups done" in (only_bc := render_status("tiny", "smoke", [done[0]]))
    assert "nothing left" in only_bc
    # The store alone says the group is done once its run directory is gone.
    shutil.rmtree(run_dir)
    assert [s.state for s in experiment_status("tiny", "smoke", tiny["work"], tiny["results"])] == [
        "done",
        "queued",
    ]
    from poil.cli import main

    where = ["--work", args["work"], "--results", args["results"]]
    main(["status", "tiny", "--scale", "smoke", *where])
    full = capsys.readouterr().out.splitlines()
    assert "1 of 2 groups done" in full[0] and len(full) > 4  # the line of totals, then a table
    # Several experiments in one call (NAME:SCALE overrides --scale), one line each with --brief
    main(["status", "tiny", "tiny:smoke", "--scale", "full", "--brief", *where])
    brief = capsys.readouterr().out.splitlines()
    assert brief[0].startswith("tiny at scale full: 0 of 2 groups done") and brief[1] == full[0]
    # then one line over both: full's two groups and smoke's POIL, none with a measured rate
    # (full's BC is three members wide, smoke's two)
    assert brief[2] == (
        "All 2 experiments: 3 groups left (shared ones counted once); no estimate of the time left."
    )
    main(["status", "tiny", "tiny", "--brief", *where])  # the same groups twice count once
    assert capsys.readouterr().out.splitlines()[2].startswith("All 2 experiments: 1 groups left")
    main(["status", "tiny", "--brief", *where])  # one experiment: its line only
    assert len(capsys.readouterr().out.splitlines()) == 1
    with pytest.raises(SystemExit):
        main(["status", "tiny", "tiny:huge", *where])
    out, err = capsys.readouterr()
    assert out == "" and "scale 'huge' in 'tiny:huge'" in err  # checked before printing


def test_table_refresh_drops_rows_of_cells_the_experiment_no_longer_has(tiny, capsys):
    """`poil table --refresh` rebuilds the store from the run directories, training nothing:
    rows of a method the experiment no longer has go (as after a CHOSEN_READING switch), the
    finished groups' rows stay, also once their run directories are gone."""
    from poil.cli import main

    args = {k: str(v) for k, v in tiny.items()}
    store = reproduce("tiny", "smoke", progress=False, only_methods=("BC",), **args)
    rows = read_store(store)
    write_store(store, rows + [{**r, "method": "Gone"} for r in rows])
    table = ["table", "tiny", "--scale", "smoke", "--results", args["results"]]
    main([*table, "--refresh", "--work", args["work"]])
    assert sorted(map(_key, read_store(store))) == sorted(map(_key, rows))
    assert "| BC |" in capsys.readouterr().out  # then the table, as without --refresh
    shutil.rmtree(tiny["work"])
    main([*table, "--refresh", "--work", args["work"]])
    assert sorted(map(_key, read_store(store))) == sorted(map(_key, rows))
    assert not tiny["work"].exists()  # nothing trained


def test_cells_that_set_a_hyper_parameter_others_leave_default_group_apart():
    data = ex.MUJOCO["hopper"]

    def cell(method, **hp):
        return ex.Cell("x", method, "poil", "hopper", data, traj=1, hparams=ex.hp_items(**hp))

    cells = [
        cell("λ=0", beta=0.2, lam=0.0),
        cell("λ=1", beta=0.2, lam=1.0),
        cell("λ=0 lr", beta=0.2, lam=0.0, lr=1e-3),
        cell("λ=1 lr", beta=0.2, lam=1.0, lr=1e-3),
    ]
    plain, fast = ex.groups(cells)
    assert [c.method for c in plain.cells] == ["λ=0", "λ=1"]
    assert plain.grid == {"beta": (0.2,), "lam": (0.0, 1.0)}
    assert fast.grid == {"beta": (0.2,), "lam": (0.0, 1.0), "lr": (1e-3,)}
    assert json.loads(fast.key)[-1] == "lr=0.001" and json.loads(plain.key)[-1] == "gauss"
    # The group that sets no learning rate is the one other experiments have (same run).
    assert plain.key == ex.groups(cells[:2])[0].key


def test_the_readings_study():
    e = ex.get_experiment("readings")
    readings = [r.name for r in ex.READINGS]
    assert readings[:2] == ["R0", "H1"]  # the queue's order: the default, then tanh + detach
    cells = {(c.method, c.task, c.selection): c for c in e.cells}
    assert len(cells) == len(e.cells)  # every cell names one (method, task, slice)
    h1 = cells[("POIL λ=0 · H1", "door", "demos5000")]
    assert h1.head == "tanh" and dict(h1.options) == {"negative_grad": "detach"}
    # "w/o stochastic" keeps its mean negative differentiable under a detaching reading
    mean = cells[("POIL w/o both · H1′", "pen", "demos5000")]
    assert dict(mean.options) == {"negative": "mean", "sigmoid": False, "log_std": "vector"}
    assert dict(cells[("BC · H1′", "hopper", "traj1")].options) == {"log_std": "vector"}
    assert dict(cells[("BC · H5", "door", "demos5000")].hparams) == {"lr": 1e-3}
    assert cells[("BC · H4", "walker2d-v4", "traj1")].data.task == "walker2d-v4"
    assert cells[("BC · H3", "hopper", "traj1")].data.actions == "sample"
    assert "zoo_tqc" in cells[("POIL λ=0 · H2", "hopper", "traj1")].data.expert
    assert not any(c.task in ("door", "pen") for c in e.cells if c.method.endswith("· H4"))
    h1e_h4 = [c for c in e.cells if c.method.endswith("· H1ε+H4")]
    assert {c.task for c in h1e_h4} == {"walker2d-v4"} and len(h1e_h4) == 3  # BC, POIL λ 1, 0
    assert {dict(c.options)["tanh_eps"] for c in h1e_h4} == {1e-3}
    wide = [c for c in e.cells if c.method.endswith("· H1ε0.01")]
    assert {c.task for c in wide} == {"halfcheetah", "hopper", "walker2d", "door", "pen"}
    assert {dict(c.options)["tanh_eps"] for c in wide} == {1e-2}
    keys = [g.key for g in ex.groups(e.cells)]
    assert len(keys) == len(set(keys))
    # R0's Adroit BC and POIL are Table 2's groups: trained once, for both.
    table2 = {g.key for g in ex.groups(ex.get_experiment("table2").cells)}
    assert len(table2 & set(keys)) == 4
    for c in e.cells:  # every cell's options are TrainConfig fields
        train_config(next(g for g in ex.groups(e.cells) if c in g.cells), ex.SCALES["smoke"], "d")


def test_the_chosen_reading_at_full_scale_shares_the_runs_it_can():
    """The *_reading experiments run CHOSEN_READING (tanh + detach + the ±0.999 clamp) on
    Tables 1, 3, 4 and Figure 2; H1's full-scale runs keep their own names (*_reading_h1) and
    share the groups other experiments have (table1_heads' tanh BC, table3's tanh columns); a
    group trains once, and every option is a TrainConfig field."""

    def keyed(name: str) -> dict:
        return {g.key: g for g in ex.groups(ex.get_experiment(name).cells)}

    t1, t3, t4, f2 = (keyed(f"{n}_reading") for n in ("table1", "table3", "table4", "fig2"))
    assert ex.CHOSEN_READING == "H1ε"
    assert len(ex.get_experiment("table1_reading").cells) == 3 * 3 * 3  # tasks x traj x method
    first = ex.get_experiment("table1_reading").cells[:9]
    assert {c.traj for c in first} == {1}  # traj 1 of every task first: the screen's slices
    chosen = [c for g in (*t1.values(), *t3.values(), *f2.values()) for c in g.cells]
    assert {c.head for c in chosen} == {"tanh"}
    assert {dict(c.options)["tanh_eps"] for c in chosen} == {1e-3}
    sampled = [c for c in chosen if c.algo == "poil" and dict(c.options).get("negative") is None]
    assert sampled and {dict(c.options)["negative_grad"] for c in sampled} == {"detach"}
    assert {c.method for g in t3.values() for c in g.cells} == {
        f"{m} · H1ε"
        for m in ("BC", "POIL", "POIL w/o sigmoid", "POIL w/o stochastic", "POIL w/o both")
    }
    # The screen's traj-1 and door / pen groups are the same programs at another scale only.
    assert not set(t1) & set(keyed("table1_heads"))
    h1, h3 = keyed("table1_reading_h1"), keyed("table3_reading_h1")
    bc_tanh = {k for k, g in keyed("table1_heads").items() if g.cells[0].algo == "bc"} & set(h1)
    assert len(bc_tanh) == 9
    assert len(set(h3) & set(keyed("table3"))) == 4 * 4  # all but 'w/o sigmoid' (no detach)
    assert {c.method for g in h1.values() for c in g.cells} == {
        f"{m} · H1" for m in ("BC", "POIL λ=1", "POIL λ=0")
    }
    mcnn = [g for g in t4.values() if g.cells[0].algo == "mcnn"]
    assert len(mcnn) == 12 and {g.cells[0].head for g in mcnn} == {"gauss"}
    assert set(g.key for g in mcnn) <= set(keyed("table4"))  # MCNN as the paper ran it
    assert len(f2) == 15 and all(len(g.cells) == 7 for g in f2.values())  # one per task and β
    for e in (
        "table1_reading",
        "table3_reading",
        "table4_reading",
        "fig2_reading",
        "table1_reading_h1",
        "table3_reading_h1",
    ):
        for g in ex.groups(ex.get_experiment(e).cells):
            train_config(g, ex.SCALES["smoke"], "d")


def test_table3_negative_adds_only_the_detached_mean_rows():
    """table3_negative's new programs are the two mean-negative rows under stop-gradient; its
    other columns are table3_reading's groups at full scale and the screen's at reduced."""
    e = ex.get_experiment("table3_negative")
    keyed = {g.key: g for g in ex.groups(e.cells)}
    known = {
        g.key for n in ("readings", "table3_reading") for g in ex.groups(ex.get_experiment(n).cells)
    }
    new = [g.cells[0] for k, g in keyed.items() if k not in known]
    assert len(keyed) == 2 * 7 and len(new) == 2 * 2
    assert {c.method for c in new} == {f"{m} · H1ε" for m, _ in ex.MEAN_DETACHED_VARIANTS}
    assert all(dict(c.options)["negative_grad"] == "detach" for c in new)
    assert all(dict(c.options)["negative"] == "mean" for c in new)
    # the differentiable mean rows keep their gradient (no negative_grad): table3_reading's
    cells = {(c.method, c.task): c for c in e.cells}
    assert "negative_grad" not in dict(cells[("POIL w/o both · H1ε", "pen")].options)
    assert e.comparisons[0] == (
        "POIL w/o stochastic, μ detached · H1ε",
        "POIL w/o stochastic · H1ε",
    )
    for g in keyed.values():
        train_config(g, ex.SCALES["smoke"], "d")


def test_table1_mechanism_adds_only_poil_with_its_negative_stopped():
    """table1_mechanism's new programs are POIL λ=0 under H1 with the negative's gradient
    stopped, one per Table 1 slice; its other columns are table1_reading_h1's groups."""
    e = ex.get_experiment("table1_mechanism")
    keyed = {g.key: g for g in ex.groups(e.cells)}
    known = {g.key for g in ex.groups(ex.get_experiment("table1_reading_h1").cells)}
    new = [g for k, g in keyed.items() if k not in known]
    assert len(keyed) == 27 and len(new) == 9
    assert {(g.cells[0].task, g.cells[0].traj) for g in new} == {
        (t, k) for t in ex.MUJOCO for k in (1, 2, 3)
    }
    for g in new:
        (cell,) = g.cells
        assert cell.method == f"{ex.STOPPED_NEGATIVE} · H1" and cell.head == "tanh"
        assert dict(cell.options) == {"negative_grad": "stop"}
        assert dict(cell.hparams) == {"beta": 0.2, "lam": 0.0}
        train_config(g, ex.SCALES["smoke"], "d")


def test_the_readings_table_puts_each_slices_readings_together(tmp_path):
    from poil.envs.tasks import get_task

    def row(m, task, v, sel="traj1", seed=0, metric="last10_return"):
        return {
            "experiment": "readings",
            "scale": "reduced",
            "method": m,
            "task": task,
            "dataset": "d",
            "selection": sel,
            "seed": seed,
            "hparams": "{}",
            "step": 20000,
            "metric": metric,
            "value": v,
        }

    rows = [
        row("BC · R0", "hopper", 3000.0),
        row("POIL λ=0 · H1", "hopper", 500.0),
        row("BC · H4", "hopper-v4", 1500.0),
    ]
    # H1: POIL λ=0 beats BC on both seeds of hopper; "w/o both" collapses on door and pen
    for seed, (bc, poil) in enumerate(((10.0, 40.0), (12.0, 44.0))):
        rows += [
            row("BC · H1", "hopper", bc, seed=seed, metric="last10_score"),
            row("POIL λ=0 · H1", "hopper", poil, seed=seed, metric="last10_score"),
        ]
    rows += [
        row("POIL w/o both · H1", "door", -52.7, sel="demos5000"),
        row("POIL w/o both · H1", "pen", 2000.0, sel="demos5000"),
        row("POIL w/o both · R0", "door", -50.0, sel="demos5000"),
        row("POIL w/o both · R0", "pen", 200.0, sel="demos5000"),
    ]
    write_store(tmp_path / "readings" / "reduced" / "results.csv", rows)
    markdown, _ = render("readings", "reduced", tmp_path)
    lines = [x for x in markdown.splitlines() if x.startswith("| hopper")]
    on_hopper = [r.name for r in ex.READINGS if any(t.startswith("hopper") for t, _ in r.mujoco)]
    assert [x.split(" | ")[2] for x in lines] == on_hopper  # H1ε+H4 has Walker2d only
    assert lines[0].startswith("| hopper | traj1 | R0 | **3000.0 ± 0.0**<br>paper 1548.3")
    assert "500.0 ± 0.0" in lines[1] and "paper 3501.7" in lines[1]  # Table 1's POIL λ=0
    h4 = lines[on_hopper.index("H4")]
    assert h4.startswith("| hopper-v4 | traj1 | H4 | **1500.0 ± 0.0**<br>paper 1548.3")
    assert "| task | data | reading | BC | POIL λ=1 | POIL λ=0 | POIL w/o sigmoid |" in markdown
    summary = {x.split(" | ")[0][2:]: x for x in markdown.splitlines() if x.startswith("| H")}
    summary["R0"] = next(x for x in markdown.splitlines() if x.startswith("| R0 | "))
    assert "| 1 | 11.0 [10.0, 12.0] | 42.0 [40.0, 44.0] | 1.00 |" in summary["H1"]
    door, pen = get_task("door").normalized_score, get_task("pen").normalized_score
    assert f"{door(-52.7):.1f} / {pen(2000.0):.1f}: no collapse" in summary["H1"]
    assert f"{door(-50.0):.1f} / {pen(200.0):.1f}: collapses" in summary["R0"]
    # H1's cells beside the paper's: hopper POIL λ=0 500 (paper 3501.67), w/o both on door
    # -52.7 (-52.73) and on pen 2000 (253.26)
    distance = (3001.67 / 3501.67 + 0.03 / 52.73 + 1746.74 / 253.26) / 3
    assert f"| {distance:.2f} (3) |" in summary["H1"]
    assert "n/a (MuJoCo only)" in summary["H4"]


def test_provenance_holds_no_machine_path():
    """Every store's commands, run directories and datasets are relative to the repository or
    named by their role (<work>, <data-root>): commands anyone can rerun."""
    import shlex

    from poil.reproduce.portable import portable_command, portable_path

    assert portable_path("/x/runs/reproduce/full/abc123") == "<work>/full/abc123"
    assert portable_path("/home/u/.minari/datasets/poil-reproduce/door/d-v0") == (
        "<data-root>/poil-reproduce/door/d-v0"
    )
    assert portable_command("poil reproduce t --work /w/runs --data-root /d --results r") == (
        "poil reproduce t --work WORK_DIR --data-root DATA_ROOT --results r"
    )
    assert portable_command("poil reproduce t --experts ../shared/experts") == (
        "poil reproduce t --experts EXPERTS_DIR"  # the reader's own, wherever ours was
    )
    results = Path(__file__).resolve().parents[1] / "results"
    for prov_path in results.glob("*/*/provenance.json"):
        prov = json.loads(prov_path.read_text())
        words = [w for c in prov["commands"] for w in shlex.split(c)]
        paths = [e.get(k, "") for e in prov["groups"].values() for k in ("run_dir", "dataset")]
        for value in words + paths:
            assert not value.startswith(("/", "..")), (prov_path, value)


def test_a_stores_printed_command_reruns_as_printed(tmp_path):
    """The "Made with" line of a store made with every folder given outside the repository
    names each folder's flag by its role; the reader's own folders put in, it runs (a fresh
    process, as a shell would) and finds the store complete. That pass, which trains nothing,
    adds no command."""
    import shlex
    import subprocess
    import sys

    experts = tmp_path / "experts"
    (experts / "mujoco").mkdir(parents=True)
    shutil.copy(embedded.expert_path("hopper"), experts / "mujoco" / "hopper.npz")
    folders = {"--experts": experts, "--work": tmp_path / "work"}
    folders |= {"--results": tmp_path / "results", "--data-root": tmp_path / "minari"}
    tiny = [sys.executable, str(Path(__file__).with_name("kill_target.py"))]  # poil reproduce tiny
    given = ["--methods", "BC", *(w for flag, path in folders.items() for w in (flag, str(path)))]
    subprocess.run([*tiny, *given], check=True, capture_output=True)
    store = tmp_path / "results" / "tiny" / "smoke"
    (printed,) = re.findall(r"Made with `([^`]*)`", (store / "table.md").read_text())
    assert printed == (
        "poil reproduce tiny --scale smoke --no-progress --methods BC --experts EXPERTS_DIR "
        "--work WORK_DIR --results RESULTS_DIR --data-root DATA_ROOT"
    )
    roles = {"EXPERTS_DIR": "--experts", "WORK_DIR": "--work", "RESULTS_DIR": "--results"}
    roles["DATA_ROOT"] = "--data-root"
    words = [str(folders[roles[w]]) if w in roles else w for w in shlex.split(printed)]
    prefix = ["poil", "reproduce", "tiny", "--scale", "smoke", "--no-progress"]
    assert words[: len(prefix)] == prefix  # what kill_target.py puts before its arguments
    before = (store / "results.csv").read_text()
    subprocess.run([*tiny, *words[len(prefix) :]], check=True, capture_output=True)
    assert (store / "results.csv").read_text() == before
    assert json.loads((store / "provenance.json").read_text())["commands"] == [printed]
    assert re.findall(r"Made with `([^`]*)`", (store / "table.md").read_text()) == [printed]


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


def test_deadline_parses_a_time_or_a_span():
    from datetime import datetime

    from poil.reproduce.deadline import parse_deadline

    assert parse_deadline("90m", now=1000.0) == 1000.0 + 5400
    assert parse_deadline("2h30m", now=0.0) == 9000.0
    assert parse_deadline("45s", now=0.0) == 45.0
    at = "2026-12-19T02:40:00"
    assert parse_deadline(at) == datetime.fromisoformat(at).timestamp()
    assert parse_deadline("2026-12-19T02:40:00+00:00") == 1797648000.0
    for bad in ("", "soon", "2h30", "m", "2026-13-40"):
        with pytest.raises(ValueError, match="deadline: expected an ISO-8601 time"):
            parse_deadline(bad)


def test_a_deadline_leaves_the_groups_that_would_not_finish(tiny, monkeypatch, capsys):
    from poil.reproduce.deadline import MARGIN, SLACK_S, deadline_check
    from poil.reproduce.status import experiment_status

    args = {k: str(v) for k, v in tiny.items()}
    # BC finishes first and measures its time per member-step; POIL's two-λ group is refused.
    reproduce(
        "tiny",
        "smoke",
        fits=lambda g: "no time" if g.cells[0].algo == "poil" else None,
        progress=False,
        **args,
    )
    assert "left to a later run" in capsys.readouterr().out
    bc, poil = experiment_status("tiny", "smoke", tiny["work"], tiny["results"])
    assert (bc.state, poil.state) == ("done", "queued")
    assert not group_dir(tiny["work"], "smoke", poil.group).exists()  # nothing started

    # A BC group not yet run (another head) goes by BC's measured rate: 2 members x 40 steps.
    data = ex.get_experiment("tiny").cells[0].data
    cell = ex.Cell("later", "BC · tanh", "bc", "hopper", data, traj=1, head="tanh")
    monkeypatch.setitem(ex.EXPERIMENTS, "later", ex.Experiment("later", "-", "later", (cell,)))
    (later,) = ex.groups((cell,))
    need = MARGIN * bc.core_s / (2 * 40) * (2 * 40) + SLACK_S
    for spare, fits in ((+1.0, True), (-1.0, False)):
        check = deadline_check(
            1000.0 + need + spare,
            "later",
            "smoke",
            tiny["work"],
            tiny["results"],
            cores=1,
            clock=lambda: 1000.0,
        )
        assert (check(later) is None) == fits
        # An algorithm no finished group measured starts whatever the deadline.
        assert check(poil.group) is None
    refused = deadline_check(
        1000.0, "later", "smoke", tiny["work"], tiny["results"], cores=1, clock=lambda: 1000.0
    )(later)
    assert refused is not None and "min to finish from step 0" in refused
    with pytest.raises(ValueError, match="local executor only"):
        reproduce("tiny", "smoke", executor="ray", fits=lambda g: None, **args)


def test_a_resumable_deadline_starts_the_groups_that_would_not_finish_last(tiny, capsys):
    """Run directories that outlive the sitting: a group that would not finish in time waits
    for the ones that would, then starts all the same."""
    from poil.reproduce.status import experiment_status

    args = {k: str(v) for k, v in tiny.items()}
    order: list[str] = []

    def fits(g):  # POIL first in the experiment, refused; BC fits
        order.append(g.cells[0].algo)
        return "no time" if g.cells[0].algo == "poil" else None

    exp = ex.get_experiment("tiny")
    assert [g.cells[0].algo for g in ex.groups(exp.cells)] == ["bc", "poil"]
    reversed_exp = ex.Experiment("tiny_rev", "-", "tiny_rev", tuple(reversed(exp.cells)))
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(ex.EXPERIMENTS, "tiny_rev", reversed_exp)
        reproduce("tiny_rev", "smoke", fits=fits, resumable=True, progress=True, **args)
        out = capsys.readouterr().out
        statuses = experiment_status("tiny_rev", "smoke", tiny["work"], tiny["results"])
    assert order == ["poil", "bc"]  # asked once each: the refused group is not asked again
    assert "after the groups that fit" in out and "left to a later run" not in out
    assert [s.state for s in statuses] == ["done", "done"]
    lines = [x for x in out.splitlines() if x.startswith("done ")]
    assert [json.loads(x.split(" ", 1)[1].rsplit(" (", 1)[0])[0] for x in lines] == ["bc", "poil"]


def test_a_deadline_counts_the_data_preparation_still_ahead(tiny, monkeypatch):
    from dataclasses import replace

    from poil.reproduce.deadline import MARGIN, SLACK_S, deadline_check
    from poil.reproduce.status import (
        PREPARE,
        experiment_status,
        preparation_rates,
        prepare_s_left,
        train_core_s_left,
    )
    from poil.train.run_dir import RunDir

    data = ex.get_experiment("tiny").cells[0].data
    cell = ex.Cell("prep", "MCNN", "mcnn", "hopper", data, traj=1)
    later = ex.Cell("prep_later", "MCNN · tanh", "mcnn", "hopper", data, traj=1, head="tanh")
    for name, c in (("prep", cell), ("prep_later", later)):
        monkeypatch.setitem(ex.EXPERIMENTS, name, ex.Experiment(name, "-", name, (c,)))
    reproduce("prep", "smoke", progress=False, **{k: str(v) for k, v in tiny.items()})
    (done,) = experiment_status("prep", "smoke", tiny["work"], tiny["results"])
    run_dir = group_dir(tiny["work"], "smoke", done.group)
    # The memories' build time: one timing record of its own, apart from the training's.
    lines = [json.loads(x) for x in (run_dir / "timing.jsonl").read_text().splitlines()]
    assert [sorted(t) for t in lines if "step" not in t] == [["prepare_s"]]
    measured = RunDir(run_dir).prepare_seconds()
    assert done.prepare_s > 0 and done.prepare_s == pytest.approx(measured, abs=0.05)
    assert RunDir(run_dir).wall_seconds() == pytest.approx(
        sum(t["train_s"] + t.get("eval_s", 0.0) for t in lines if "step" in t), rel=0.5
    )
    prov = json.loads((tiny["results"] / "prep" / "smoke" / "provenance.json").read_text())
    assert prov["groups"][done.group.key]["prepare_s"] == pytest.approx(measured, abs=0.05)

    # A queued group on the same data (another head) has the same preparation ahead of it;
    # one whose memories are built has none; other demonstration counts scale by their square.
    rates = preparation_rates([done])
    (queued,) = experiment_status("prep_later", "smoke", tiny["work"], tiny["results"])
    assert queued.state == "queued" and prepare_s_left(queued, rates) == done.prepare_s
    assert prepare_s_left(replace(queued, state="started", prepared=True), rates) == 0.0
    with_demos = replace(done, group=replace(done.group, cells=(replace(cell, demos=100),)))
    per_demo2 = preparation_rates([with_demos])
    assert per_demo2[(PREPARE, "mcnn", "hopper")] == pytest.approx(done.prepare_s / 100**2)
    on_300 = replace(queued, group=replace(queued.group, cells=(replace(later, demos=300),)))
    assert prepare_s_left(on_300, per_demo2) == pytest.approx(9 * done.prepare_s)
    # From the largest count measured: a small count's time is mostly fixed costs.
    on_20 = replace(
        with_demos,
        group=replace(done.group, cells=(replace(cell, demos=20),)),
        prepare_s=done.prepare_s,
    )
    on_200 = replace(
        with_demos,
        group=replace(done.group, cells=(replace(cell, demos=200),)),
        prepare_s=2 * done.prepare_s,
    )
    both = preparation_rates([on_20, on_200])
    assert both[(PREPARE, "mcnn", "hopper")] == pytest.approx(2 * done.prepare_s / 200**2)
    assert prepare_s_left(on_300, both) == pytest.approx(2 * done.prepare_s * 1.5**2)

    # The deadline adds it, on one core, to the training's estimate.
    (group,) = ex.groups((later,))
    check = deadline_check(0.0, "prep_later", "smoke", tiny["work"], tiny["results"], cores=1)
    assert check(group) is not None
    statuses = experiment_status("prep", "smoke", tiny["work"], tiny["results"])
    train_s = train_core_s_left(
        queued,
        preparation_rates(statuses)
        | {("mcnn", "hopper"): done.core_s / (done.members * done.total)},
    )
    need = MARGIN * train_s + done.prepare_s + SLACK_S
    for spare, fits in ((+1.0, True), (-1.0, False)):
        check = deadline_check(
            1000.0 + need + spare,
            "prep_later",
            "smoke",
            tiny["work"],
            tiny["results"],
            cores=1,
            clock=lambda: 1000.0,
        )
        assert (check(group) is None) == fits


def test_the_recorded_command_leaves_the_deadline_out():
    from poil.cli.reproduce import _without_deadline

    argv = [
        "reproduce",
        "table2",
        "--deadline",
        "2h",
        "--scale",
        "full",
        "--deadline=3h",
        "--resumable",
    ]
    assert _without_deadline(argv) == ["reproduce", "table2", "--scale", "full"]


def test_a_collected_dataset_is_used_only_with_the_expert_that_made_it(tmp_path):
    """The queue reuses a dataset only when the expert file behind it is the one its metadata
    records (by sha256); another file is refused by its path."""
    import hashlib

    from poil.data.dataset import DataError
    from poil.reproduce.data import check_expert

    expert = tmp_path / "expert.npz"
    expert.write_bytes(b"the expert's bytes")
    target = tmp_path / "data-v0"
    (target / "data").mkdir(parents=True)
    sha = hashlib.sha256(expert.read_bytes()).hexdigest()
    (target / "data" / "metadata.json").write_text(json.dumps({"poil": {"expert_sha256": sha}}))
    check_expert(target, expert)
    expert.write_bytes(b"another expert")
    with pytest.raises(DataError, match=f"{expert}: expert file changed since {target}"):
        check_expert(target, expert)
