"""``poil plot`` (``poil.reproduce.plot``): the figures are written, Figure 2 from its grid,
the legend inside the figure, the panels in the tables' order."""

import json
from pathlib import Path

import pytest

from poil.reproduce import experiments as ex
from poil.reproduce.store import write_store
from tests.store_rows import store_row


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


def test_learning_curve_panels_sort_numbers_as_numbers():
    from poil.reproduce.plot import _natural_key

    keys = [("pen", "demos1000"), ("door", "demos500"), ("door", "demos1000"), ("door", "demos100")]
    assert sorted(keys, key=_natural_key) == [
        ("door", "demos100"),
        ("door", "demos500"),
        ("door", "demos1000"),
        ("pen", "demos1000"),
    ]


def test_learning_curve_panels_follow_the_tables_rows():
    from poil.reproduce.plot import panel_order

    table2 = ex.get_experiment("table2")
    tasks = [task for task, _ in panel_order(table2, {(c.task, c.selection) for c in table2.cells})]
    assert tasks == list(dict.fromkeys(c.task for c in table2.cells))
    assert tasks[:2] == ["pen", "hammer"]  # the paper's order, not the alphabet's
    # A panel no cell names goes last.
    assert panel_order(table2, [("zzz", "x"), ("door", "demos5000")])[0] == ("door", "demos5000")
