"""``poil reproduce --deadline`` (``poil.reproduce.deadline``): start only the groups that
will finish in time."""

import json

import pytest

from poil.reproduce import experiments as ex
from poil.reproduce.runner import reproduce
from poil.reproduce.work import group_dir


def test_deadline_parses_a_time_or_a_span():
    from datetime import datetime

    from poil.reproduce.deadline import parse_deadline

    assert parse_deadline("90m", now=1000.0) == 1000.0 + 5400
    assert parse_deadline("2h30m", now=0.0) == 9000.0
    assert parse_deadline("45s", now=0.0) == 45.0
    at = "2026-12-19T02:40:00"
    assert parse_deadline(at) == datetime.fromisoformat(at).timestamp()
    assert parse_deadline("2026-12-19T02:40:00+00:00") == 1797648000.0
    for bad in ("", "soon", "2h30", "m", "2026-13-40"):
        with pytest.raises(ValueError, match="deadline: expected an ISO-8601 time"):
            parse_deadline(bad)


def test_a_deadline_leaves_the_groups_that_would_not_finish(tiny, monkeypatch, capsys):
    from poil.reproduce.deadline import MARGIN, SLACK_S, deadline_check
    from poil.reproduce.status import experiment_status

    args = {k: str(v) for k, v in tiny.items()}
    # BC finishes first and measures its time per member-step; POIL's two-λ group is refused.
    reproduce(
        "tiny",
        "smoke",
        fits=lambda g: "no time" if g.cells[0].algo == "poil" else None,
        progress=False,
        **args,
    )
    assert "left to a later run" in capsys.readouterr().out
    bc, poil = experiment_status("tiny", "smoke", tiny["work"], tiny["results"])
    assert (bc.state, poil.state) == ("done", "queued")
    assert not group_dir(tiny["work"], "smoke", poil.group).exists()  # nothing started

    # A BC group not yet run (another head) goes by BC's measured rate: 2 members x 40 steps.
    data = ex.get_experiment("tiny").cells[0].data
    cell = ex.Cell("later", "BC · tanh", "bc", "hopper", data, traj=1, head="tanh")
    monkeypatch.setitem(ex.EXPERIMENTS, "later", ex.Experiment("later", "-", "later", (cell,)))
    (later,) = ex.groups((cell,))
    need = MARGIN * bc.core_s / (2 * 40) * (2 * 40) + SLACK_S
    for spare, fits in ((+1.0, True), (-1.0, False)):
        check = deadline_check(
            1000.0 + need + spare,
            "later",
            "smoke",
            tiny["work"],
            tiny["results"],
            cores=1,
            clock=lambda: 1000.0,
        )
        assert (check(later) is None) == fits
        # An algorithm no finished group measured starts whatever the deadline.
        assert check(poil.group) is None
    refused = deadline_check(
        1000.0, "later", "smoke", tiny["work"], tiny["results"], cores=1, clock=lambda: 1000.0
    )(later)
    assert refused is not None and "min to finish from step 0" in refused
    with pytest.raises(ValueError, match="local executor only"):
        reproduce("tiny", "smoke", executor="ray", fits=lambda g: None, **args)


def test_a_resumable_deadline_starts_the_groups_that_would_not_finish_last(tiny, capsys):
    """Run directories that outlive the sitting: a group that would not finish in time waits
    for the ones that would, then starts all the same."""
    from poil.reproduce.status import experiment_status

    args = {k: str(v) for k, v in tiny.items()}
    order: list[str] = []

    def fits(g):  # POIL first in the experiment, refused; BC fits
        order.append(g.cells[0].algo)
        return "no time" if g.cells[0].algo == "poil" else None

    exp = ex.get_experiment("tiny")
    assert [g.cells[0].algo for g in ex.groups(exp.cells)] == ["bc", "poil"]
    reversed_exp = ex.Experiment("tiny_rev", "-", "tiny_rev", tuple(reversed(exp.cells)))
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(ex.EXPERIMENTS, "tiny_rev", reversed_exp)
        reproduce("tiny_rev", "smoke", fits=fits, resumable=True, progress=True, **args)
        out = capsys.readouterr().out
        statuses = experiment_status("tiny_rev", "smoke", tiny["work"], tiny["results"])
    assert order == ["poil", "bc"]  # asked once each: the refused group is not asked again
    assert "after the groups that fit" in out and "left to a later run" not in out
    assert [s.state for s in statuses] == ["done", "done"]
    lines = [x for x in out.splitlines() if x.startswith("done ")]
    assert [json.loads(x.split(" ", 1)[1].rsplit(" (", 1)[0])[0] for x in lines] == ["bc", "poil"]


def test_a_deadline_counts_the_data_preparation_still_ahead(tiny, monkeypatch):
    from dataclasses import replace

    from poil.reproduce.deadline import MARGIN, SLACK_S, deadline_check
    from poil.reproduce.status import (
        PREPARE,
        experiment_status,
        preparation_rates,
        prepare_s_left,
        train_core_s_left,
    )
    from poil.training.run_dir import RunDir

    data = ex.get_experiment("tiny").cells[0].data
    cell = ex.Cell("prep", "MCNN", "mcnn", "hopper", data, traj=1)
    later = ex.Cell("prep_later", "MCNN · tanh", "mcnn", "hopper", data, traj=1, head="tanh")
    for name, c in (("prep", cell), ("prep_later", later)):
        monkeypatch.setitem(ex.EXPERIMENTS, name, ex.Experiment(name, "-", name, (c,)))
    reproduce("prep", "smoke", progress=False, **{k: str(v) for k, v in tiny.items()})
    (done,) = experiment_status("prep", "smoke", tiny["work"], tiny["results"])
    run_dir = group_dir(tiny["work"], "smoke", done.group)
    # The memories' build time: one timing record of its own, apart from the training's.
    lines = [json.loads(x) for x in (run_dir / "timing.jsonl").read_text().splitlines()]
    assert [sorted(t) for t in lines if "step" not in t] == [["prepare_s"]]
    measured = RunDir(run_dir).prepare_seconds()
    assert done.prepare_s > 0 and done.prepare_s == pytest.approx(measured, abs=0.05)
    assert RunDir(run_dir).wall_seconds() == pytest.approx(
        sum(t["train_s"] + t.get("eval_s", 0.0) for t in lines if "step" in t), rel=0.5
    )
    prov = json.loads((tiny["results"] / "prep" / "smoke" / "provenance.json").read_text())
    assert prov["groups"][done.group.key]["prepare_s"] == pytest.approx(measured, abs=0.05)

    # A queued group on the same data (another head) has the same preparation ahead of it;
    # one whose memories are built has none; other demonstration counts scale by their square.
    rates = preparation_rates([done])
    (queued,) = experiment_status("prep_later", "smoke", tiny["work"], tiny["results"])
    assert queued.state == "queued" and prepare_s_left(queued, rates) == done.prepare_s
    assert prepare_s_left(replace(queued, state="started", prepared=True), rates) == 0.0
    with_demos = replace(done, group=replace(done.group, cells=(replace(cell, demos=100),)))
    per_demo2 = preparation_rates([with_demos])
    assert per_demo2[(PREPARE, "mcnn", "hopper")] == pytest.approx(done.prepare_s / 100**2)
    on_300 = replace(queued, group=replace(queued.group, cells=(replace(later, demos=300),)))
    assert prepare_s_left(on_300, per_demo2) == pytest.approx(9 * done.prepare_s)
    # From the largest count measured: a small count's time is mostly fixed costs.
    on_20 = replace(
        with_demos,
        group=replace(done.group, cells=(replace(cell, demos=20),)),
        prepare_s=done.prepare_s,
    )
    on_200 = replace(
        with_demos,
        group=replace(done.group, cells=(replace(cell, demos=200),)),
        prepare_s=2 * done.prepare_s,
    )
    both = preparation_rates([on_20, on_200])
    assert both[(PREPARE, "mcnn", "hopper")] == pytest.approx(2 * done.prepare_s / 200**2)
    assert prepare_s_left(on_300, both) == pytest.approx(2 * done.prepare_s * 1.5**2)

    # The deadline adds it, on one core, to the training's estimate.
    (group,) = ex.groups((later,))
    check = deadline_check(0.0, "prep_later", "smoke", tiny["work"], tiny["results"], cores=1)
    assert check(group) is not None
    statuses = experiment_status("prep", "smoke", tiny["work"], tiny["results"])
    train_s = train_core_s_left(
        queued,
        preparation_rates(statuses)
        | {("mcnn", "hopper"): done.core_s / (done.members * done.total)},
    )
    need = MARGIN * train_s + done.prepare_s + SLACK_S
    for spare, fits in ((+1.0, True), (-1.0, False)):
        check = deadline_check(
            1000.0 + need + spare,
            "prep_later",
            "smoke",
            tiny["work"],
            tiny["results"],
            cores=1,
            clock=lambda: 1000.0,
        )
        assert (check(group) is None) == fits
