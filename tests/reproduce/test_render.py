"""``poil table`` (``poil.reproduce.render``) on hand-made stores: the paper's layout with
its numbers beside ours, the comparisons, cells that are one run, the readings table."""

import csv

from poil.reproduce import experiments as ex
from poil.reproduce.render import render
from poil.reproduce.store import COLUMNS, write_store
from tests.store_rows import score_rows, store_row, write_scores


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
    rows = [store_row(scale="reduced", step=20000, value=1000.0)]
    write_store(tmp_path / "table1" / "reduced" / "results.csv", rows)
    markdown, _ = render("table1", "reduced", tmp_path)
    assert "20000 steps" in markdown and "100k" not in markdown and "100000" not in markdown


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
    store = score_rows("POIL · gauss", "a", [10, 10]) + score_rows("BC · gauss", "a", [5, 5])
    store += score_rows("POIL · tanh", "b", [1, 3]) + score_rows("BC · tanh", "b", [2, 2])
    lines = comparison_lines(pairs, store)
    assert "| POIL · gauss | BC · gauss | 1 | 10.0 [10.0, 10.0] | 5.0 [5.0, 5.0] | 1.00 |" in lines
    assert "| POIL · tanh | BC · tanh | 1 | 2.0 [1.0, 3.0] | 2.0 [2.0, 2.0] | 0.50 |" in lines
    assert "| BC · tanh | BC · gauss | 0 | — | — | — |" in lines  # no slice in common yet
    # Every pair an experiment asks for names two of its columns.
    for name in ("table1_heads", "table3"):
        exp = get_experiment(name)
        columns = {c.method for c in exp.cells}
        assert exp.comparisons and {m for pair in exp.comparisons for m in pair} <= columns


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
    write_scores(tmp_path, "table4", "smoke", rows)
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


def test_the_readings_table_puts_each_slices_readings_together(tmp_path):
    from poil.envs.tasks import get_task

    def row(m, task, v, sel="traj1", seed=0, metric="last10_return"):
        return store_row(
            experiment="readings",
            scale="reduced",
            method=m,
            task=task,
            selection=sel,
            seed=seed,
            step=20000,
            metric=metric,
            value=v,
        )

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


def test_each_header_stands_over_its_own_methods_cells(tmp_path):
    """Every method of Table 1 a value of its own: under each column's header, that method's
    number (two seeds of one value: mean, std 0), wherever the markdown puts the columns."""
    import re

    methods = ["BC", "IQ-Learn", "MCNN", "O-DICE", "POIL λ=1", "POIL λ=0"]
    value = {m: 1000.0 + 111.0 * i for i, m in enumerate(methods)}
    rows = [store_row(method=m, seed=seed, value=value[m]) for m in methods for seed in (0, 1)]
    write_store(tmp_path / "table1" / "full" / "results.csv", rows)
    markdown, _ = render("table1", "full", tmp_path)
    lines = markdown.splitlines()
    line = next(x for x in lines if x.startswith("| hopper | traj1 |"))
    header = next(x for x in reversed(lines[: lines.index(line)]) if x.startswith("| task"))
    names = [c.strip() for c in header.strip("|").split("|")]
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert len(names) == len(cells) and set(methods) <= set(names)
    for name, cell in zip(names, cells, strict=True):
        if name in value:
            number = re.sub(r"[*<>/u]", "", cell.split("<br>")[0]).strip()
            assert number == f"{value[name]:.1f} ± 0.0", (name, cell)
