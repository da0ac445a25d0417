"""``poil index``: results/README.md's index of the stores, rewritten between its markers."""

import json

from poil.cli import main
from poil.reproduce import experiments as ex
from poil.reproduce.refresh import scale_settings
from poil.reproduce.results_index import BEGIN, END
from poil.reproduce.store import store_path, write_store
from poil.reproduce.work import group_dir
from tests.store_rows import store_row


def _table1_store(results, work):
    """Table 1 at full scale with BC's rows on hopper and its group's timing: 1200 s on 3
    cores, with a second group (O-DICE) timed but holding no row."""
    rows = [store_row(seed=seed, value=100.0 + seed) for seed in range(3)]
    write_store(store_path(results, "table1", "full"), rows)
    hopper = {
        g.cells[0].algo: g
        for g in ex.groups(ex.get_experiment("table1").cells)
        if g.cells[0].task == "hopper" and g.cells[0].traj == 1
    }
    groups = {
        hopper[a].key: {"run_dir": str(group_dir(work, "full", hopper[a])), "wall_s": s, **c}
        for a, s, c in (("bc", 1200.0, {"cpu_cores": 3}), ("odice", 7200.0, {}))
    }
    (results / "table1" / "full" / "provenance.json").write_text(
        json.dumps({"title": "Table 1", "scale_settings": scale_settings("full"), "groups": groups})
    )


def test_index_replaces_the_old_index_and_keeps_the_hand_written_part(tmp_path):
    results, work = tmp_path / "results", tmp_path / "work"
    _table1_store(results, work)
    old = "<!-- index: made by scripts/results_index.py, do not edit by hand -->"
    (results / "README.md").write_text(f"# Results\n\nBy hand.\n\n{old}\nstale\n{END}\nAfter.\n")
    main(["index", "--results", str(results), "--work", str(work)])
    text = (results / "README.md").read_text()
    head, index = text.split(f"\n{BEGIN}\n")
    assert head == "# Results\n\nBy hand.\n" and index.endswith(f"\n{END}\nAfter.\n")
    assert "stale" not in text and old not in text
    total = len(ex.groups(ex.get_experiment("table1").cells))
    # one method; 1200 s × 3 cores + 7200 s × 1 core (cpu_cores defaults to 1) is 3 core-hours
    row = next(line for line in index.splitlines() if line.startswith("| table1 |"))
    assert row.startswith("| table1 | full | Table 1 | 1 | ")
    assert row.endswith(f" / {total} | no | [table](table1/full/table.md) | 3.00 |")
    others = sorted(set(ex.EXPERIMENTS) - {"table1"})
    assert "No store yet: " + ", ".join(f"`{n}`" for n in others) + "." in index
    # Run again: the same file, the index not doubled
    main(["index", "--results", str(results), "--work", str(work)])
    assert (results / "README.md").read_text() == text


def test_index_is_appended_to_a_readme_without_markers(tmp_path):
    results, work = tmp_path / "results", tmp_path / "work"
    _table1_store(results, work)
    (results / "README.md").write_text("# Results\n\nNo index yet.\n")
    main(["index", "--results", str(results), "--work", str(work)])
    text = (results / "README.md").read_text()
    assert text.startswith(f"# Results\n\nNo index yet.\n\n{BEGIN}\n| experiment | scale |")
    assert text.endswith(f"{END}\n")
