"""The summary's headline keys say what they hold (``last_k``: how many evaluations), and the
summaries of older run directories (``last10_*``) read the same, in the results store too."""

from __future__ import annotations

import dataclasses
import json

from poil.reproduce import experiments as ex
from poil.reproduce.store import group_rows
from poil.training.run import train
from poil.training.run_dir import RunDir, with_last_k_names
from poil.training.summary import LAST_K
from tests.pendulum import tiny_config

OLD_NAMES = {"last_k_return": "last10_return", "last_k_score": "last10_score"}


def as_written_before(summary: dict) -> dict:
    """``summary`` as poil wrote it before the keys said k: ``last10_*`` and
    ``eval_steps_in_last10``, no ``last_k``."""

    def old(entry: dict, steps: bool) -> dict:
        out = {OLD_NAMES.get(k, k): v for k, v in entry.items() if k != "last_k"}
        if steps:
            out["eval_steps_in_last10"] = out.pop("last_k_steps")
        return out

    members = [old(m, steps=True) for m in summary["members"]]
    groups = [old(g, steps=False) for g in summary["groups"]]
    return {**summary, "members": members, "groups": groups}


def test_an_older_summary_reads_under_todays_names_and_gives_the_same_store_rows(
    demo_path, tmp_path
):
    run_dir = tmp_path / "run"
    summary = train(tiny_config(demo_path, steps=40, beta=(0.2, 0.5)), run_dir, progress=False)
    assert LAST_K == 10 and all(m["last_k"] == 2 for m in summary["members"])
    exp = ex.EXPERIMENTS["table1"]
    group = ex.groups(exp.cells)[0]
    # one cell that every member stands for (no hyper-parameters to match)
    group = dataclasses.replace(group, cells=(dataclasses.replace(group.cells[0], hparams=()),))
    rows = group_rows(exp, "smoke", group, run_dir)
    headline = [r for r in rows if r["metric"].startswith("last10_")]
    assert [r["value"] for r in headline if r["metric"] == "last10_return"] == [
        m["last_k_return"] for m in summary["members"]
    ]

    old = as_written_before(summary)
    assert "last_k" not in json.dumps([old["members"], old["groups"]])
    RunDir(run_dir).write_summary(old)
    assert RunDir(run_dir).read_summary() == with_last_k_names(old)
    assert with_last_k_names(old)["members"] == summary["members"]
    assert with_last_k_names(old)["groups"] == summary["groups"]
    assert group_rows(exp, "smoke", group, run_dir) == rows  # the store's rows: unchanged
    assert with_last_k_names(summary) is summary  # today's: as it is
