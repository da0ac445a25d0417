"""``poil claims``: each claim of docs/REPORT.md decided from the stores, and Figure 2's
statements and verdict (``poil.reproduce.figure2_verdict``) against hand-made grids."""

import json

from poil.cli import main
from poil.reproduce.figure2_verdict import (
    falling_trend_p,
    figure2_verdict,
    lam_seed_lines,
    ratio_pairs,
    seed_resampling_lines,
)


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


def test_figure2_pairs_cells_of_equal_lambda_over_beta_apart_from_equal_lambda():
    mean = {
        (0.1, 0.2): 1000.0,
        (0.2, 0.4): 1100.0,
        (0.5, 1.0): 900.0,
        (0.2, 0.2): 1500.0,
        (0.2, 0.0): 3000.0,
    }
    ratio, same_lam = ratio_pairs(mean)
    assert sorted(ratio) == [100.0, 100.0, 200.0]  # λ/β = 2 thrice; λ = 0 left out
    assert same_lam == [500.0]  # λ = 0.2 at β = 0.1 and 0.2


def test_figure2_trend_test_reads_a_grid_that_falls_with_its_columns():
    lams = (0.0, 0.2, 0.4, 1.0, 3.0)
    falling = {
        (b, lam): 4000.0 - 300 * i + b for b in (0.1, 0.2, 0.5, 1.0) for i, lam in enumerate(lams)
    }
    p, blocks = falling_trend_p(falling)
    assert blocks == 4 and p < 0.01
    rising = {(b, lam): -v for (b, lam), v in falling.items()}
    assert falling_trend_p(rising)[0] > 0.99
    # A row missing a column is left out; one complete row is not a test.
    partial = {k: v for k, v in falling.items() if k[0] <= 0.2 and k != (0.2, 3.0)}
    assert falling_trend_p(partial) is None


def test_figure2_verdict_applies_the_reports_criteria():
    betas, lams = (0.1, 0.2, 0.5, 0.8, 1.0), (0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 3.0)
    # the paper's figure: the return falls with λ and peaks at β = 0.2, on every task
    paper = {(b, lam): 4000.0 - 100 * lam - 50 * abs(b - 0.2) for b in betas for lam in lams}
    tasks = ("halfcheetah", "hopper", "walker2d")
    assert figure2_verdict({t: dict(paper) for t in tasks}).startswith(
        "verdict reproduced: statements 1, 2, 3, 4 hold"
    )
    # rising with λ on one task: (1), (2) and (4) fail there; (3) still holds on all three
    rising = {(b, lam): 4000.0 + 100 * lam - 50 * abs(b - 0.2) for b in betas for lam in lams}
    out = figure2_verdict({"halfcheetah": rising, "hopper": paper, "walker2d": paper})
    assert out == (
        "verdict partly: statement 3 holds; each holds on (1) hopper, walker2d, (2) hopper, "
        "walker2d, (3) halfcheetah, hopper, walker2d, (4) hopper, walker2d"
    )
    # two tasks complete: what they decide, and what the third can still change
    part = {k: v for k, v in paper.items() if k[0] <= 0.2}
    out = figure2_verdict({"halfcheetah": rising, "hopper": paper, "walker2d": part})
    assert out == (
        "verdict pending (84 of 105 cells); on the complete halfcheetah, hopper: statement 3 "
        "holds, statements 1, 2, 4 fail; so partly"
    )
    out = figure2_verdict({"halfcheetah": paper, "hopper": paper, "walker2d": part})
    assert out == (
        "verdict pending (84 of 105 cells); on the complete halfcheetah, hopper: statement 3 "
        "holds, statements 1, 2, 4 open; so partly or reproduced"
    )
    del paper[(1.0, 3.0)]
    assert figure2_verdict({t: paper for t in tasks}) == "verdict pending (102 of 105 cells)"


def test_figure2_seed_lines_tell_a_column_of_failing_seeds_from_one_that_falls():
    # at λ > 0 seed 0 fails at every β, seeds 1 and 2 hold their λ = 0 return
    rows = [
        {
            "task": "hopper",
            "seed": seed,
            "metric": metric,
            "hparams": json.dumps({"beta": b, "lam": lam}),
            "value": 1000.0 if lam > 0 and seed == 0 else 3000.0 + seed + b,
        }
        for b in (0.2, 1.0)
        for lam in (0.0, 1.0)
        for seed in range(3)
        for metric in ("return", "last10_return")
    ]
    per_lam, per_seed = lam_seed_lines(rows)
    # λ = 1's median seed is λ = 0's; its lowest is seed 0's failure
    assert per_lam == "hopper seeds per λ (median / lowest): λ=0 3002 / 3000, λ=1 3002 / 1000"
    assert per_seed == (
        "hopper λ > 0 per seed (median / lowest): seed=0 1000 / 1000, seed=1 3002 / 3001, "
        "seed=2 3003 / 3002"
    )


def test_figure2_seed_resampling_counts_the_draws_a_statement_survives():
    betas, lams = (0.1, 0.2, 0.5, 0.8, 1.0), (0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 3.0)

    def value(b, lam, seed):  # the paper's grid; seed 0 alone lifts (β = 1, λ = 0.2) over it
        return (
            4000.0
            - 100 * lam
            - 50 * abs(b - 0.2)
            + (1000.0 if (b, lam, seed) == (1.0, 0.2, 0) else 0)
        )

    rows = [
        {
            "task": task,
            "seed": seed,
            "metric": "last10_return",
            "hparams": json.dumps({"beta": b, "lam": lam}),
            "value": value(b, lam, seed),
        }
        for task in ("hopper", "walker2d")
        for b in betas
        for lam in lams
        for seed in range(3)
        if task == "hopper" or b < 1.0  # walker2d incomplete: left out
    ]
    # (β = 0.2, λ = 0) stays the best cell only in the 2³ draws without seed 0
    assert seed_resampling_lines(rows) == [
        "hopper statements held over 27 seed resamplings: (1) 27, (2) 27, (3) 27, (4) 8"
    ]
