"""The experiment model (``poil.reproduce.model``): cells group into the members of one
program only where their settings are a product; a missing algorithm is reported."""

import json

import pytest

from poil.reproduce import experiments as ex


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


def test_missing_algorithms_are_reported_not_skipped():
    data = ex.MUJOCO["hopper"]
    cells = (ex.Cell("x", "DMIL", "dmil", "hopper", data, traj=1),)
    assert cells[0].missing and ex.groups(cells) == []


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


def test_a_method_typed_in_ascii_is_the_method():
    from poil.reproduce.model import method_named

    known = {
        "POIL λ=0 · H1ε",
        "POIL λ=1 · H1ε",
        "BC · H1′",
        "POIL w/o stochastic, μ detached · H1ε",
    }
    assert method_named("POIL lambda=0 · H1eps", known) == "POIL λ=0 · H1ε"
    assert method_named("poil lam=1 h1e", known) == "POIL λ=1 · H1ε"
    assert method_named("BC H1'", known) == "BC · H1′"
    assert method_named("POIL w/o stochastic, mu detached . H1eps", known) == (
        "POIL w/o stochastic, μ detached · H1ε"
    )
    assert method_named("POIL λ=0 · H1ε", known) == "POIL λ=0 · H1ε"
    assert method_named("POIL lambda=2", known) == "POIL lambda=2"  # none: the caller refuses


def test_select_takes_an_ascii_method_name():
    from poil.reproduce.experiments import get_experiment
    from poil.reproduce.model import groups
    from poil.reproduce.runner import select

    todo = groups(get_experiment("table1_init").cells)
    picked = select(todo, "table1_init", ("hopper",), ("POIL lambda=0 . I1",))
    assert {c.method for g in picked for c in g.cells} == {"POIL λ=0 · I1"}
    with pytest.raises(ValueError, match="unknown method"):
        select(todo, "table1_init", (), ("POIL lambda=3",))
