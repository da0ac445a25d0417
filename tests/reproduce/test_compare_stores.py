"""``poil compare`` (``poil.reproduce.compare_stores``): one store's method against others'."""

import json

import pytest

from tests.store_rows import score_rows, write_scores


def test_compare_crosses_stores_without_pooling_a_method_name_they_share(tmp_path, capsys):
    from poil.cli import main
    from poil.reproduce.compare_stores import compare_lines, compare_stores

    # table1:full has BC on slices a and b; table1_reading:full has its own "BC" (other
    # numbers: must not pool with table1's) and the POIL compared, on slice a only.
    write_scores(
        tmp_path, "table1", "full", score_rows("BC", "a", [20, 20]) + score_rows("BC", "b", [99])
    )
    mine = score_rows("POIL λ=0 · H1", "a", [30, 40]) + score_rows("BC", "a", [50, 50])
    write_scores(tmp_path, "table1_reading", "full", mine, dataset="e")
    a = "table1_reading:full:POIL λ=0 · H1"
    entries = compare_stores(a, ["table1:full:BC", "table1_reading:full"], tmp_path)
    assert [e["b"] for e in entries] == ["table1:full:BC", "table1_reading:full:BC"]  # A not in
    own, other = entries
    assert own["slices"] == [("a", "traj=1")] and own["p_a_better"] == 1.0
    assert own["b_iqm"][0] == 20.0  # table1's BC over slice a alone, not with 99 from b
    assert other["p_a_better"] == 0.0 and other["b_iqm"][0] == 50.0  # not pooled with 20
    assert own["datasets_differ"] == [("a", "traj=1")]  # e against d: said, not hidden
    lines = compare_lines(entries)
    assert "| table1:full:BC | 1 | 35.0 [30.0, 40.0] | 20.0 [20.0, 20.0] | 1.00 |" in lines
    assert any(x.startswith("Note: table1:full:BC read other datasets") for x in lines)
    figure = tmp_path / "figures" / "a_vs_bc.png"
    main(
        [
            "compare",
            a,
            "table1:full:BC",
            "--results",
            str(tmp_path),
            "--json",
            "--plot",
            str(figure),
        ]
    )
    assert json.loads(capsys.readouterr().out)[0]["p_a_better"] == 1.0
    assert figure.stat().st_size > 0 and figure.with_suffix(".svg").is_file()
    for bad, message in (
        (["table1_reading:full", "table1:full"], "is not EXPERIMENT:SCALE:METHOD"),
        ([a, "table1:huge"], "scale 'huge'"),
        ([a, "nope:full"], "unknown experiment 'nope'"),
        ([a, "table2:full"], "no results store"),
        ([a, "table1:full:POIL"], "has no method 'POIL': it has ['BC']"),
        ([a], "name at least one method"),
    ):
        with pytest.raises(SystemExit):
            main(["compare", *bad, "--results", str(tmp_path)])
        out, err = capsys.readouterr()
        assert out == "" and message in err, (bad, err)
