"""``poil claims`` (``poil.reproduce.claims``): each claim of docs/REPORT.md decided from the
stores."""

import json

from poil.cli import main


def test_poil_claims_decides_each_claim_from_the_stores(tmp_path, capsys):
    from poil.reproduce.experiments import CHOSEN_READING as R
    from poil.reproduce.store import store_path, write_store

    def rows(experiment, method, task, values, metric="last10_score", sel="traj1", hp="{}"):
        return [
            {
                "experiment": experiment,
                "scale": "full",
                "method": method,
                "task": task,
                "dataset": "d",
                "selection": sel,
                "seed": i,
                "hparams": hp,
                "step": 100000,
                "metric": metric,
                "value": v,
            }
            for i, v in enumerate(values)
        ]

    stores = {
        "table1": rows("table1", "BC", "hopper", [50.0, 60.0])
        + rows("table1", "BC", "hopper", [90.0, 110.0], metric="last10_return"),
        "table1_reading": rows("table1_reading", f"POIL λ=0 · {R}", "hopper", [70.0, 80.0])
        + rows("table1_reading", f"BC · {R}", "hopper", [10.0, 90.0]),
        "table3_reading": rows("table3_reading", f"POIL w/o both · {R}", "door", [0.1, 0.3])
        + rows("table3_reading", f"POIL w/o both · {R}", "pen", [40.0, 50.0]),
        # door from 100 and 500 demonstrations: POIL above MCNN+MLP at 100 only; no BC run
        "table4_reading": [
            r
            for method, sel, v in (
                (f"POIL · {R}", "demos100", 3000.0),
                ("MCNN+MLP", "demos100", 2900.0),
                (f"POIL · {R}", "demos500", 3000.0),
                ("MCNN+MLP", "demos500", 3010.0),
            )
            for r in rows("table4_reading", method, "door", [v], metric="last10_return", sel=sel)
        ],
        "fig2_reading": [
            r
            for beta, lam, v in (
                (0.2, 0.0, 3000.0),
                (0.2, 3.0, 1000.0),
                (1.0, 0.0, 2000.0),
                (1.0, 3.0, 2500.0),
            )
            for r in rows(
                "fig2_reading",
                f"β={beta:g} λ={lam:g} · {R}",
                "hopper",
                [v],
                metric="last10_return",
                hp=json.dumps({"beta": beta, "lam": lam}),
            )
        ],
    }
    for experiment, store in stores.items():
        write_store(store_path(tmp_path, experiment, "full"), store)
    # Table 1's provenance: BC and O-DICE on hopper traj 1 done, 3 members x 100k steps each
    from poil.reproduce import experiments as ex
    from poil.reproduce.refresh import scale_settings
    from poil.reproduce.work import group_dir

    hopper = {
        g.cells[0].algo: g
        for g in ex.groups(ex.get_experiment("table1").cells)
        if g.cells[0].task == "hopper" and g.cells[0].traj == 1
    }
    entries = {
        hopper[a].key: {
            "run_dir": str(group_dir(tmp_path / "w", "full", hopper[a])),
            "wall_s": wall,
            "cpu_cores": 1,
        }
        for a, wall in (("bc", 1200.0), ("odice", 7200.0))
    }
    (tmp_path / "table1" / "full" / "provenance.json").write_text(
        json.dumps({"scale_settings": scale_settings("full"), "groups": entries})
    )
    main(["claims", "--results", str(tmp_path), "--work", str(tmp_path / "w")])
    out = capsys.readouterr().out
    assert (
        f"| table1_reading:full:BC · {R} | 1 | 75.0 [70.0, 80.0] | 50.0 [10.0, 90.0] | 0.50 |"
        in out
    )
    assert "| table1:full:BC | 1 | 75.0 [70.0, 80.0] | 55.0 [50.0, 60.0] | 1.00 |" in out
    assert "door 0.2, pen 45.0: collapses on 1 of 2 tasks" in out
    # λ = 0 beats λ = 3 at β = 0.2 only; β = 0.2 beats β = 1 at λ = 0 only; (0.2, 0) tops the grid
    assert (
        "fig2_reading:full: hopper λ=0 best at 1 of 2 β, λ=3 below λ=0 at 1 of 2 β, ρ(λ, return) "
        "median +0.00 over 2 β, β=0.2 best at 1 of 2 λ, (β=0.2, λ=0) ranks 1 of 4" in out
    )
    assert (
        "fig2_reading:full: hopper seeds per λ (median / lowest): λ=0 2500 / 2000, λ=3 1750 / 1000"
        in out
    )
    # seed 0 holds the λ = 3 cells here: 1000 and 2500
    assert "fig2_reading:full: hopper λ > 0 per seed (median / lowest): seed=0 1750 / 1000" in out
    assert "fig2:reduced: pending: no run of it yet" in out
    assert (
        f"table4_reading:full: POIL · {R}: door above MCNN+MLP at 1 of 2; door against BC · {R} "
        "pending" in out
    )
    assert "table4:reduced: pending: no run of it yet" in out
    assert "pending: no results store" in out  # Table 2 and 4 have no store here
    # 1200 core-s over 3 x 100k member-steps is 4 ms; O-DICE's 7200 is six times that
    assert (
        "table1:full, 2 groups: bc 4.00 (3 members, 1.00× BC); odice 24.00 (3 members, 6.00× BC)"
        in out
    )
    assert "table3:full: pending" in out
    assert "table1:full: BC 0.100 (1 slices)" in out  # seeds' std 10 over mean 100
    assert "table1_reading:full: pending" in out  # its store has no return rows here
