"""``poil table --refresh`` (``poil.reproduce.refresh``): the store rebuilt from the run
directories, training nothing."""

import shutil

from poil.reproduce.runner import reproduce
from poil.reproduce.store import read_store, write_store
from tests.store_rows import row_key


def test_table_refresh_drops_rows_of_cells_the_experiment_no_longer_has(tiny, capsys):
    """`poil table --refresh` rebuilds the store from the run directories, training nothing:
    rows of a method the experiment no longer has go (as after a CHOSEN_READING switch), the
    finished groups' rows stay, also once their run directories are gone."""
    from poil.cli import main

    args = {k: str(v) for k, v in tiny.items()}
    store = reproduce("tiny", "smoke", progress=False, only_methods=("BC",), **args)
    rows = read_store(store)
    write_store(store, rows + [{**r, "method": "Gone"} for r in rows])
    table = ["table", "tiny", "--scale", "smoke", "--results", args["results"]]
    main([*table, "--refresh", "--work", args["work"]])
    assert sorted(map(row_key, read_store(store))) == sorted(map(row_key, rows))
    assert "| BC |" in capsys.readouterr().out  # then the table, as without --refresh
    shutil.rmtree(tiny["work"])
    main([*table, "--refresh", "--work", args["work"]])
    assert sorted(map(row_key, read_store(store))) == sorted(map(row_key, rows))
    assert not tiny["work"].exists()  # nothing trained
