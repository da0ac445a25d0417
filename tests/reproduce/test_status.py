"""``poil status`` (``poil.reproduce.status``): each group's state and the time left, read
without touching the runs."""

import shutil

import pytest

from poil.reproduce import experiments as ex
from poil.reproduce.runner import reproduce, train_config
from poil.reproduce.work import group_dir
from poil.training.run import train


def test_status_reports_each_group_without_touching_the_runs(tiny, capsys):
    from dataclasses import replace

    from poil.reproduce.data import ensure_data
    from poil.reproduce.status import (
        estimate_rates,
        experiment_status,
        member_step_rates,
        queue_line,
        remaining_core_s,
        render_status,
    )

    args = {k: str(v) for k, v in tiny.items()}
    bc, poil = ex.groups(ex.get_experiment("tiny").cells)
    sc = ex.SCALES["smoke"]
    run_dir = group_dir(tiny["work"], "smoke", bc)
    dataset = ensure_data(bc.cells[0], sc, tiny["experts"], tiny["data_root"])
    train(train_config(bc, sc, dataset), run_dir, progress=False, stop_after=20)
    before = sorted((p.name, p.stat().st_mtime_ns) for p in run_dir.iterdir())

    started = experiment_status("tiny", "smoke", tiny["work"], tiny["results"])
    assert [(s.state, s.step, s.total, s.members) for s in started] == [
        ("started", 20, 40, 2),
        ("queued", 0, 40, 4),  # POIL's two λ × two seeds
    ]
    assert started[0].core_s > 0 and started[0].idle_s >= 0
    assert remaining_core_s(started, member_step_rates(started)) == (0.0, 2)  # nothing measured
    text = render_status("tiny", "smoke", started)
    assert "0 of 2 groups done" in text and "Not implemented: DMIL (dmil)" in text
    assert "no estimate of the time left" in text
    assert sorted((p.name, p.stat().st_mtime_ns) for p in run_dir.iterdir()) == before

    reproduce("tiny", "smoke", progress=False, only_methods=("BC",), **args)
    done = experiment_status("tiny", "smoke", tiny["work"], tiny["results"])
    assert [s.state for s in done] == ["done", "queued"]
    rates = member_step_rates(done)
    assert rates[("bc", "hopper")] == pytest.approx(done[0].core_s / (2 * 40))
    assert rates[("bc", "hopper", 2)] == rates[("bc", "hopper")]  # one width measured
    # A width measured only at another scale lends its rate; one measured here does not.
    wide = replace(done[0], members=8, core_s=done[0].core_s)
    lent = estimate_rates([], [wide])
    assert lent == {("bc", "hopper", 8): pytest.approx(done[0].core_s / (8 * 40))}
    assert estimate_rates([done[0]], [done[0]]) == rates
    # A group of a measured width goes by that width's rate before its task's.
    queued = replace(done[0], state="queued", step=0)
    by_width = {("bc", "hopper", 2): 1.0, ("bc", "hopper"): 9.0}
    assert remaining_core_s([queued], by_width) == (80.0, 0)
    hour = {("bc", "hopper", 2): 3600.0 / 80}  # the queued group's 80 member-steps: one hour
    twice = queue_line([("smoke", [queued], hour), ("smoke", [queued], hour)])
    assert (
        twice
        == "All 2 experiments: 1 groups left (shared ones counted once); about 1.0 core-hours left."
    )
    assert "2 groups left" in queue_line([("smoke", [queued], hour), ("full", [queued], hour)])
    assert queue_line([("smoke", [done[0]], hour)]).endswith(
        "0 groups left (shared ones counted once); nothing left."
    )
    assert remaining_core_s(done, rates) == (0.0, 1)  # no POIL group measured yet
    assert member_step_rates(done + done) == rates  # a group two experiments share counts once
    # A BC group half-way would need half the measured BC time per member-step.
    halfway = replace(done[0], state="started", step=20)
    assert remaining_core_s([done[0], halfway], rates) == (pytest.approx(done[0].core_s / 2), 0)
    assert "core-hours left (from finished" in render_status("tiny", "smoke", [done[0], halfway])
    assert "1 of 1 groups done" in (only_bc := render_status("tiny", "smoke", [done[0]]))
    assert "nothing left" in only_bc
    # The store alone says the group is done once its run directory is gone.
    shutil.rmtree(run_dir)
    assert [s.state for s in experiment_status("tiny", "smoke", tiny["work"], tiny["results"])] == [
        "done",
        "queued",
    ]
    from poil.cli import main

    where = ["--work", args["work"], "--results", args["results"]]
    main(["status", "tiny", "--scale", "smoke", *where])
    full = capsys.readouterr().out.splitlines()
    assert "1 of 2 groups done" in full[0] and len(full) > 4  # the line of totals, then a table
    # Several experiments in one call (NAME:SCALE overrides --scale), one line each with --brief
    main(["status", "tiny", "tiny:smoke", "--scale", "full", "--brief", *where])
    brief = capsys.readouterr().out.splitlines()
    assert brief[0].startswith("tiny at scale full: 0 of 2 groups done") and brief[1] == full[0]
    # then one line over both: full's two groups and smoke's POIL, none with a measured rate
    # (full's BC is three members wide, smoke's two)
    assert brief[2] == (
        "All 2 experiments: 3 groups left (shared ones counted once); no estimate of the time left."
    )
    main(["status", "tiny", "tiny", "--brief", *where])  # the same groups twice count once
    assert capsys.readouterr().out.splitlines()[2].startswith("All 2 experiments: 1 groups left")
    main(["status", "tiny", "--brief", *where])  # one experiment: its line only
    assert len(capsys.readouterr().out.splitlines()) == 1
    with pytest.raises(SystemExit):
        main(["status", "tiny", "tiny:huge", *where])
    out, err = capsys.readouterr()
    assert out == "" and "scale 'huge' in 'tiny:huge'" in err  # checked before printing
