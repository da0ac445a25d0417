"""``poil beyond``: which loss from one demonstration, each loss against the BC of its own
store over the slices both have, on a hand-made ``table1_prefs`` store (and no store yet for
the chosen reading's)."""

import json

import numpy as np
import pytest

from poil.cli import main
from poil.reproduce import beyond
from poil.reproduce.aggregate import probability_of_improvement, probability_of_improvement_ci
from poil.reproduce.store import store_dir, store_path, write_store
from tests.store_rows import store_row

SCORES = {
    # method: {selection: the three seeds' normalised last-10 scores}, all on hopper
    "BC": {"traj1": [10.0, 11.0, 12.0], "traj2": [90.0, 91.0, 92.0]},
    "POIL λ=0": {"traj1": [50.0, 51.0, 52.0], "traj2": [95.0, 96.0, 97.0]},
    "POIL λ=1": {"traj1": [80.0, 81.0, 82.0]},  # in the store, compared with nothing
    "SimPO": {"traj1": [30.0, 31.0, 32.0]},  # above BC, below POIL λ=0
    "SLiC-HF": {"traj1": [10.0, 11.0, 12.0]},  # BC's equal
    "RRHF": {"traj1": [0.0, 1.0, 2.0]},  # below BC
    "DPO (BC reference)": {"traj3": [70.0, 71.0, 72.0]},  # no slice BC has
}


READING_SCORES = {
    # the chosen reading's columns (the reading's name after each): BC lower than R0's, and
    # POIL λ=0 above it and above R0's BC on both slices, below R0's POIL λ=0 on both
    "BC": {"traj1": [0.0, 1.0, 2.0], "traj2": [40.0, 41.0, 42.0]},
    "POIL λ=0": {"traj1": [20.0, 21.0, 22.0], "traj2": [92.5, 93.0, 93.5]},
}


def _prefs_store(results, experiment="table1_prefs", scores=SCORES, reading=""):
    rows = [
        store_row(
            experiment=experiment,
            scale="reduced",
            method=f"{method} · {reading}" if reading else method,
            selection=selection,
            seed=seed,
            step=20000,
            metric="last10_score",
            value=value,
        )
        for method, by_selection in scores.items()
        for selection, values in by_selection.items()
        for seed, value in enumerate(values)
    ]
    write_store(store_path(results, experiment, "reduced"), rows)
    groups = {f"group {i}": {} for i in range(9)}
    (store_dir(results, experiment, "reduced") / "provenance.json").write_text(
        json.dumps({"groups": groups})
    )


def test_each_loss_is_compared_with_its_own_stores_bc_over_the_slices_both_have(tmp_path):
    _prefs_store(tmp_path)
    rows = beyond.beyond_rows(tmp_path)
    r0 = {r.loss: r for r in rows if r.reading == "R0"}
    assert list(r0) == ["BC", *beyond.LOSSES]
    assert all(r.expected == 27 for r in rows)  # 9 slices x 3 seeds each
    # BC's own row: its IQM over both of its slices (the middle four of six: 11, 12, 90, 91)
    assert r0["BC"].iqm[0] == 51.0 and r0["BC"].runs == 6 and r0["BC"].verdict == ""
    # SimPO against BC on traj1 alone (BC's 11, not its 51 over both slices); against
    # POIL λ=0 (the store's reference) P would be 0, against BC it is 1
    simpo = r0["SimPO"]
    assert simpo.slices == (("hopper", "traj1"),) and simpo.runs == 3
    assert simpo.iqm[0] == 31.0 and simpo.bc_iqm[0] == 11.0 and simpo.p == (1.0, 1.0, 1.0)
    assert simpo.verdict == "above"
    assert r0["POIL λ=0"].p == (1.0, 1.0, 1.0) and r0["POIL λ=0"].bc_iqm[0] == 51.0
    assert r0["RRHF"].p == (0.0, 0.0, 0.0) and r0["RRHF"].verdict == "below"
    level = r0["SLiC-HF"]
    assert level.p[0] == 0.5 and level.p[1] < 0.5 < level.p[2]
    assert level.verdict == "not separated"
    assert r0["ORPO"].pending == "not yet run" and r0["ORPO"].runs == 0
    dpo = r0["DPO (BC reference)"]
    assert dpo.pending == "no slice shared with BC yet" and dpo.runs == 3 and dpo.p is None
    # no store for the chosen reading yet: every row says so, none is compared
    h1 = [r for r in rows if r.reading == beyond.STUDIES[1].reading]
    assert len(h1) == 8 and all(r.pending == "not yet run (no store)" for r in h1)


def test_the_recommendation_is_the_rules_and_the_block_counts_what_is_in(tmp_path):
    _prefs_store(tmp_path)
    lines = beyond.block_lines(tmp_path)
    text = "\n".join(lines)
    assert "- R0 (`table1_prefs:reduced`): 9 of 72 groups, 24 of 216 runs" in text
    assert "- H1ε (`table1_prefs_reading:reduced`): no store yet (72 groups)." in text
    assert "| SimPO | R0 | 3 of 27 | 1 | 31.0 [30.0, 32.0] | 11.0 [10.0, 12.0] | " in text
    assert "| ORPO | R0 | 0 of 27 | — | not yet run | — | — | — |" in text
    assert "| ORPO | H1ε | 0 of 27 | — | not yet run (no store) | — | — | — |" in text
    (r0, h1) = [line for line in lines if line.startswith(("- R0 (so", "- H1ε (no run"))]
    assert r0.startswith("- R0 (so far 24 of 216 runs in): from one demonstration use POIL λ=0")
    assert "use POIL λ=0 or SimPO: " in r0
    assert "SimPO's IQM 31.0 [30.0, 32.0] lies above BC's 11.0 [10.0, 12.0] over the 1 slice" in r0
    assert "below BC: RRHF (P = 0.00 [0.00, 0.00])" in r0
    assert r0.endswith("not compared yet: ORPO, DPO (BC reference), BC + entropy.")
    assert h1 == "- H1ε (no run in yet): nothing to recommend yet, no loss compared with BC."
    # Without the two losses above it, BC stays: the sentence says so, with the closest loss
    rows = [r for r in beyond.beyond_rows(tmp_path) if r.loss not in ("POIL λ=0", "SimPO")]
    (none, _) = beyond.recommendation(rows)
    assert "none beats BC from one demonstration, so BC stays the loss to use" in none
    assert "the highest P(> BC) is SLiC-HF's, 0.50 [" in none


def test_poil_beyond_prints_plots_and_refreshes_the_reports_block(tmp_path, capsys):
    _prefs_store(tmp_path)
    figure = tmp_path / "report" / "which_loss.svg"
    main(["beyond", "--results", str(tmp_path), "--plot", str(figure)])
    out = capsys.readouterr().out
    assert figure.stat().st_size > 0 and figure.with_suffix(".png").is_file()
    assert "\n".join(beyond.block_lines(tmp_path)) in out
    report = tmp_path / "REPORT.md"
    report.write_text(f"Intro.\n\n{beyond.BEGIN}\nstale\n{beyond.END}\n\nAfter.\n")
    main(["beyond", "--results", str(tmp_path), "--refresh", str(report)])
    text = report.read_text()
    assert beyond.report_block(text) == beyond.block_lines(tmp_path)
    assert text.startswith("Intro.\n\n") and text.endswith("\n\nAfter.\n") and "stale" not in text
    report.write_text("No block here.\n")
    capsys.readouterr()
    with pytest.raises(SystemExit):
        main(["beyond", "--results", str(tmp_path), "--refresh", str(report)])
    assert "no beyond block" in capsys.readouterr().err


def test_poil_beyond_with_no_store_at_all_says_not_yet_run(tmp_path):
    lines = beyond.block_lines(tmp_path)
    assert sum("not yet run (no store)" in line for line in lines) == 16
    assert sum("nothing to recommend yet" in line for line in lines) == 2


def test_the_probability_of_improvements_interval():
    apart = ([np.array([3.0, 4.0, 5.0])], [np.array([0.0, 1.0, 2.0])])
    assert probability_of_improvement_ci(*apart) == (1.0, 1.0, 1.0)
    assert probability_of_improvement_ci(*apart[::-1]) == (0.0, 0.0, 0.0)
    same = [np.array([1.0, 1.0])]
    assert probability_of_improvement_ci(same, same) == (0.5, 0.5, 0.5)  # ties count a half
    x = [np.array([1.0, 4.0, 6.0]), np.array([2.0, 3.0])]
    y = [np.array([2.0, 3.0, 5.0]), np.array([2.5, 9.0])]
    point, lo, hi = probability_of_improvement_ci(x, y)
    assert point == probability_of_improvement(x, y) and lo < point < hi
    assert lo >= 0.0 and hi <= 1.0
    assert probability_of_improvement_ci(x, y) == (point, lo, hi)  # seeded: the same draws


def test_the_figures_panels_share_one_score_axis(tmp_path, monkeypatch):
    from poil import plotting
    from poil.reproduce import plot

    _prefs_store(tmp_path)
    figures = []
    monkeypatch.setattr(plotting, "save", lambda fig, path, suffixes: figures.append(fig) or [])
    plot.losses_plot(beyond.beyond_rows(tmp_path), tmp_path / "which_loss.svg")
    (r0, h1) = figures[0].axes  # the chosen reading's panel has no interval yet
    assert r0.get_xlim() == h1.get_xlim()
    lo, hi = r0.get_xlim()
    assert lo < 0.0 and hi > 97.0  # RRHF's interval from 0, POIL λ=0's up to 97


def test_the_readings_picks_are_compared_with_each_other(tmp_path):
    _prefs_store(tmp_path)
    assert beyond.block_lines(tmp_path)[-1] == (
        "- Across readings: not yet, a reading has no loss compared with BC."
    )
    reading = beyond.STUDIES[1].reading
    _prefs_store(tmp_path, "table1_prefs_reading", READING_SCORES, reading)
    rows = beyond.beyond_rows(tmp_path)
    # each reading's pick by the rule: R0's first loss above BC, the chosen reading's POIL λ=0
    assert beyond.choice(rows, "R0") == "POIL λ=0" == beyond.choice(rows, reading)
    line = beyond.block_lines(tmp_path)[-1]
    assert line.startswith(
        f"- Across readings (so far): use POIL λ=0 under R0: POIL λ=0 under R0 against "
        f"POIL λ=0 under {reading}, IQM 73.5 ["  # the middle four of 50-52 and 95-97
    )
    assert "] against 57.1 [" in line  # of 20-22 and 92.5-93.5
    assert line.endswith(
        f"over the 2 slices both have (hopper), P(R0's > {reading}'s) = 1.00 [1.00, 1.00]."
    )
    # without a loss above BC under R0 its pick is BC, here below the reading's POIL λ=0
    rows = [r for r in rows if not (r.reading == "R0" and r.verdict == "above")]
    assert beyond.choice(rows, "R0") == "BC"
    below = beyond.across_readings(rows, tmp_path)
    assert below.startswith(f"- Across readings (so far): use POIL λ=0 under {reading}: BC under")


NARROW_SCORES = {
    # the chosen reading's: POIL λ=0 above BC by the rule at 95% per interval, not at 99.3%
    "BC": {"traj1": [10.0, 11.0, 14.0], "traj2": [20.0, 21.0, 24.0]},
    "POIL λ=0": {"traj1": [13.0, 15.0, 16.0], "traj2": [23.0, 25.0, 26.0]},
}


def test_the_rules_separations_are_checked_again_corrected_for_seven_comparisons(tmp_path):
    _prefs_store(tmp_path)
    assert beyond.corrected([], tmp_path).endswith("nothing to correct, no loss is separated.")
    reading = beyond.STUDIES[1].reading
    _prefs_store(tmp_path, "table1_prefs_reading", NARROW_SCORES, reading)
    rows = beyond.beyond_rows(tmp_path)
    narrow = next(r for r in rows if r.reading == reading and r.loss == "POIL λ=0")
    assert narrow.verdict == "above"  # at 95%: 18.5 above BC's 18.25, P from 0.67
    line = beyond.corrected(rows, tmp_path)
    assert line == beyond.block_lines(tmp_path)[-2]
    assert line.startswith("- Corrected for the 7 losses each reading compares with BC")
    assert "(Bonferroni, every interval at 99.3%)" in line and beyond.CORRECTED_LEVEL > 0.99
    parts = line.split(": ", 1)[1].split("; ")
    # R0's wide separations survive; the narrow one does not
    assert [p.split("'s IQM")[0] for p in parts] == [
        "under R0, POIL λ=0",
        "under R0, SimPO",
        "under R0, RRHF",
        f"under {reading}, POIL λ=0",
    ]
    assert [p.rsplit(": ", 1)[1] for p in parts] == [
        "still above BC",
        "still above BC",
        "still below BC",
        "not separated.",
    ]
    # the corrected intervals are wider than the rule's, around the same points
    iqm = parts[3].split("IQM ")[1].split(" against")[0]
    assert iqm.startswith("19.8 [") and iqm != beyond.format_ci(narrow.iqm)
    lo = float(iqm.split("[")[1].split(",")[0])
    assert lo < narrow.iqm[1]
