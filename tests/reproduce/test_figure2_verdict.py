"""Figure 2's statements and verdict (``poil.reproduce.figure2_verdict``) against hand-made
grids."""

import json

from poil.reproduce.figure2_verdict import (
    falling_trend_p,
    figure2_verdict,
    lam_seed_lines,
    ratio_pairs,
    seed_resampling_lines,
)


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
