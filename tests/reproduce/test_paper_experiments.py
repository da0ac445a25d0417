"""The paper's experiment matrices and their beyond-the-paper twins
(``poil.reproduce.paper_experiments``): cells, methods, and the groups they share."""

from pathlib import Path

import pytest

from poil.reproduce import experiments as ex
from poil.reproduce.work import group_dir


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
