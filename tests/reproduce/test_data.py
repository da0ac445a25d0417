"""The data an experiment's groups train on (``poil.reproduce.data``): collected again after
a kill, from the experts folder given, only with the expert that made it, and by several
processes of one queue at once."""

import json
from pathlib import Path

import pytest

from poil.reproduce import experiments as ex
from poil.reproduce.runner import reproduce
from tests.reproduce.data_locks import hold_data_lock, two_datasets, wait_for


def test_data_a_kill_cut_off_is_collected_again(tiny):
    from poil.reproduce.data import collected, ensure_data

    cell = ex.get_experiment("tiny").cells[0]
    sc = ex.SCALES["smoke"]
    target = Path(ensure_data(cell, sc, tiny["experts"], tiny["data_root"]))
    assert collected(target, 1)
    meta_path = target / "data" / "metadata.json"
    meta = json.loads(meta_path.read_text())
    del meta["poil"]  # as a kill between the episodes and the final metadata leaves it
    meta_path.write_text(json.dumps(meta))
    assert not collected(target, 1)
    assert Path(ensure_data(cell, sc, tiny["experts"], tiny["data_root"])) == target
    assert collected(target, 1)


def test_experts_come_from_the_flag_else_poil_experts_and_only_data_to_collect_needs_them(
    tiny, monkeypatch, capsys
):
    from poil.data.dataset import DataError
    from poil.data.expert_files import experts_folder
    from poil.reproduce.data import ensure_data, scaled_dataset_id

    cell = ex.get_experiment("tiny").cells[0]
    sc = ex.SCALES["smoke"]
    monkeypatch.delenv("POIL_EXPERTS", raising=False)
    with pytest.raises(DataError) as raised:
        reproduce(
            "tiny",
            "smoke",
            progress=False,
            work=str(tiny["work"]),
            results=str(tiny["results"]),
            data_root=str(tiny["data_root"]),
        )
    assert str(raised.value) == (
        f"collecting {scaled_dataset_id(cell, sc)} for hopper: no folder of expert weights "
        "(pass --experts DIR or set POIL_EXPERTS=DIR; neither is set)"
    )
    assert not (tiny["data_root"] / scaled_dataset_id(cell, sc)).exists()
    # From the environment variable; then, the data collected, no experts at all.
    monkeypatch.setenv("POIL_EXPERTS", str(tiny["experts"]))
    target = ensure_data(cell, sc, experts_folder(None), tiny["data_root"])
    monkeypatch.delenv("POIL_EXPERTS")
    assert ensure_data(cell, sc, experts_folder(None), tiny["data_root"]) == target


def test_processes_of_one_queue_collect_different_datasets_at_once(tiny, monkeypatch):
    import threading

    from poil.reproduce.data import collect_all, collected, ensure_data

    sc = ex.SCALES["smoke"]
    busy, free = two_datasets(monkeypatch)
    root = tiny["data_root"]
    busy_dir, free_dir = (root / c.data.dataset_id for c in (busy, free))
    held = hold_data_lock(busy_dir)  # another process of the queue is collecting it
    try:
        assert ensure_data(busy, sc, tiny["experts"], root, wait=False) is None
        found: list[list[str]] = []
        worker = threading.Thread(
            target=lambda: found.append(collect_all([busy, free], sc, tiny["experts"], root))
        )
        worker.start()
        wait_for(lambda: collected(free_dir, 1), worker)
        # The free dataset is collected while the busy one is waited for.
        assert collected(free_dir, 1) and worker.is_alive() and not busy_dir.exists()
    finally:
        held.close()
    worker.join(120)
    assert found == [[str(busy_dir), str(free_dir)]]
    assert collected(busy_dir, 1)


def test_a_collected_dataset_is_used_only_with_the_expert_that_made_it(tmp_path):
    """The queue reuses a dataset only when the expert file behind it is the one its metadata
    records (by sha256); another file is refused by its path."""
    import hashlib

    from poil.data.dataset import DataError
    from poil.reproduce.data import check_expert

    expert = tmp_path / "expert.npz"
    expert.write_bytes(b"the expert's bytes")
    target = tmp_path / "data-v0"
    (target / "data").mkdir(parents=True)
    sha = hashlib.sha256(expert.read_bytes()).hexdigest()
    (target / "data" / "metadata.json").write_text(json.dumps({"poil": {"expert_sha256": sha}}))
    check_expert(target, expert)
    expert.write_bytes(b"another expert")
    with pytest.raises(DataError, match=f"{expert}: expert file changed since {target}"):
        check_expert(target, expert)
