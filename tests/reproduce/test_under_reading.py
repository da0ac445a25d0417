"""The experiments under a reading (``poil.reproduce.under_reading``): the chosen reading at
full scale shares the runs it can; table3_negative and table1_mechanism add only their new
programs."""

from poil.reproduce import experiments as ex
from poil.reproduce.runner import train_config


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
