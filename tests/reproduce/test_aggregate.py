"""Robust aggregates (``poil.reproduce.aggregate``) against hand-computed numbers: IQM,
bootstrap intervals, the probability of improvement, on the slices methods share."""

import numpy as np
import pytest

from tests.store_rows import score_rows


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


def test_aggregates_compare_methods_on_the_slices_all_of_them_have():
    from poil.reproduce.aggregate import aggregates

    partial = score_rows("POIL", "a", [10, 10]) + score_rows("POIL", "b", [90, 90])
    partial += score_rows("BC", "a", [5, 5])
    agg = aggregates(partial, "POIL")
    assert agg["slices"] == [("a", "traj=1")] and agg["all_slices"] == 2
    assert agg["methods"]["POIL"]["iqm"] == 10.0  # not 50: task b has no BC to compare with
    assert agg["methods"]["BC"]["p_reference_better"] == 1.0
    assert aggregates(partial + score_rows("MCNN", "b", [1]), "POIL")["methods"] == {}


def test_pairwise_compares_each_method_with_the_reference_on_the_slices_they_share():
    from poil.reproduce.aggregate import pairwise
    from poil.reproduce.render import pairwise_lines

    store = score_rows("POIL", "a", [10, 10]) + score_rows("POIL", "b", [90, 90])
    store += (
        score_rows("BC", "a", [5, 5])
        + score_rows("BC", "b", [95, 95])
        + score_rows("MCNN", "b", [1])
    )
    pairs = pairwise(store, "POIL")
    assert set(pairs) == {"BC", "MCNN"}  # no row for the reference itself
    assert pairs["BC"]["slices"] == [("a", "traj=1"), ("b", "traj=1")]
    assert pairs["BC"]["p_reference_better"] == 0.5  # wins on a, loses on b
    assert pairs["MCNN"]["slices"] == [("b", "traj=1")]
    assert pairs["MCNN"]["reference_iqm"][0] == 90.0  # POIL over b only, not over a and b
    assert pairs["MCNN"]["p_reference_better"] == 1.0
    line = "| MCNN | 1 | 1.0 [1.0, 1.0] | 90.0 [90.0, 90.0] | 1.00 |"
    assert line in pairwise_lines("POIL", store)
    assert pairwise(score_rows("BC", "a", [1]), "POIL") == {}


def test_the_bootstrap_resamples_within_each_task_not_across_them():
    """Two task slices of constant scores, 0 and 100, three seeds each: resampling seeds within
    each slice keeps three of each in every draw, so the IQM's interval is the point itself,
    through the store's rows (``aggregates``, ``compare``) as through the function; a
    bootstrap that pooled the slices would draw six of one at times, an interval 100 wide. With
    spread within the slices (0-2 and 100-102) the mean stays within [50, 52]."""
    from poil.reproduce.aggregate import aggregates, compare, stratified_bootstrap_ci

    rows = score_rows("BC", "a", [0.0] * 3) + score_rows("BC", "b", [100.0] * 3)
    rows += score_rows("POIL", "a", [0.0] * 3) + score_rows("POIL", "b", [100.0] * 3)
    assert aggregates(rows, "POIL")["methods"]["BC"] == {
        "iqm": 50.0,
        "ci95": [50.0, 50.0],
        "p_reference_better": 0.5,
    }
    assert compare(rows, "POIL", "BC")["iqm"] == (50.0, 50.0, 50.0)
    low, high = np.array([0.0, 1.0, 2.0]), np.array([100.0, 101.0, 102.0])
    point, lo, hi = stratified_bootstrap_ci([low, high], stat=np.mean, reps=4000)
    assert point == 51.0 and 50.0 <= lo < point < hi <= 52.0
    # The same scores as one slice: what stratification prevents.
    pooled = stratified_bootstrap_ci([np.concatenate([low, high])], stat=np.mean, reps=4000)
    assert pooled[2] - pooled[1] > 40.0
