"""The readings study (``poil.reproduce.readings``): each reading's cells and options, and
the groups it shares with Table 2."""

from poil.reproduce import experiments as ex
from poil.reproduce.runner import train_config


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
