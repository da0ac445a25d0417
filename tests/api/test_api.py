"""The Python API: poil.train from a file or an ExpertDataset in memory, a Run's tables,
compare and plot over your own runs, errors spelled as keywords."""

from __future__ import annotations

import json

import numpy as np
import pytest

import poil
from poil.api.compare import comparison_lines, seed_rows
from poil.reproduce.aggregate import iqm
from poil.training.run import TrainConfig
from poil.validation import ConfigError
from tests.pendulum import DEMO_TASK, controller_demonstrations

TINY = dict(
    steps=40,
    hidden=(8,),
    batch_size=16,
    chunk=20,
    eval_every=20,
    eval_dense_every=0,
    eval_episodes=2,
    progress=False,
)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """POIL with two BC weights x 2 seeds from a file, BC from episodes of it in memory."""
    place = tmp_path_factory.mktemp("api")
    data = controller_demonstrations(episodes=3)
    path = place / "demos.npz"
    from poil.data.loaders import save_npz

    save_npz(data, path)
    poil_run = poil.train(
        "poil",
        str(path),
        task=DEMO_TASK,
        seeds=2,
        traj=1,
        bc_weight=[0.0, 1.0],
        out=place / "poil",
        **TINY,
    )
    subset = poil.load_dataset(str(path)).select(episodes=[0])  # traj 1, in memory
    bc_run = poil.train("bc", subset, task=DEMO_TASK, seeds=2, out=place / "bc", **TINY)
    return poil_run, bc_run, subset, path


def test_train_returns_a_run_whose_tables_are_its_files(runs):
    poil_run, _, _, _ = runs
    assert isinstance(poil_run, poil.Run) and poil_run.finished
    cfg = poil_run.config
    assert cfg.params.bc_weight == (0.0, 1.0) and cfg.seeds == 2 and cfg.steps == 40
    ev = poil_run.evaluations
    assert list(ev.columns) == [
        "member",
        "seed",
        "beta",
        "bc_weight",
        "lr",
        "step",
        "episode",
        "return",
        "score",
        "length",
    ]
    assert len(ev) == 4 * 2 * 2  # members x evaluations x episodes
    assert sorted(ev["step"].unique()) == [20, 40]
    assert ev["score"].isna().all()  # InvertedPendulum has no reference scores
    # the curve is the mean over seeds of each member's mean return, std with ddof 0
    curves = poil_run.curves()
    row = curves[(curves["bc_weight"] == 1.0) & (curves["step"] == 40)].iloc[0]
    per_member = ev[(ev["bc_weight"] == 1.0) & (ev["step"] == 40)].groupby("member")["return"]
    means = per_member.mean().to_numpy()
    assert row["return_mean"] == pytest.approx(means.mean())
    assert row["return_std"] == pytest.approx(np.std(means))  # ddof = 0
    results = poil_run.results
    summary = json.loads((poil_run.path / "summary.json").read_text())
    assert results["last_k_return"].tolist() == [m["last_k_return"] for m in summary["members"]]
    table = poil_run.table()
    assert table["return_std"].tolist() == [g["last_k_return"]["std"] for g in summary["groups"]]
    assert table["bc_weight"].tolist() == [0.0, 1.0]


def test_a_dataset_in_memory_is_trained_on_and_recorded(runs):
    _, bc_run, subset, _ = runs
    poil_run, bc_run, subset, _ = runs
    assert "[episodes=0]" in bc_run.config.dataset
    assert bc_run.data["sha256"] == subset.digest() == poil_run.data["sha256"]
    assert bc_run.data["episodes"] == 1
    assert repr(subset).startswith("ExpertDataset(") and "1 episode(s)" in repr(subset)
    assert len(repr(subset)) < 300


def test_select_episodes_keeps_those_episodes_in_order():
    data = controller_demonstrations(episodes=3)
    picked = data.select(episodes=[2, 0])
    lengths = data.episode_lengths
    assert picked.episode_lengths.tolist() == [lengths[2], lengths[0]]
    np.testing.assert_array_equal(
        picked.observations[: lengths[2]], data.select(traj=3).observations
    )
    np.testing.assert_array_equal(picked.episode_returns(), data.episode_returns()[[2, 0]])
    with pytest.raises(ValueError, match=r"episodes=\[\.\.\.\] of indices in 0\.\.2"):
        data.select(episodes=[3])
    with pytest.raises(ValueError, match="at most one of traj=, demos= and episodes="):
        data.select(traj=1, episodes=[0])


def test_compare_is_the_claims_statistics_over_the_runs_seeds(runs):
    poil_run, bc_run, _, _ = runs
    table = poil.compare({"BC": bc_run, "POIL": poil_run}, baseline="BC", metric="return")
    assert table["method"].tolist() == [
        "BC",
        "POIL (bc_weight=0)",
        "POIL (bc_weight=1)",
    ]
    bc_returns = [m["last_k_return"] for m in bc_run.summary["members"]]
    assert table.iloc[0]["iqm"] == pytest.approx(iqm(np.array(bc_returns)))
    assert np.isnan(table.iloc[0]["p_better"])
    rows = seed_rows({"BC": bc_run, "POIL": poil_run}, "return")
    ours = [r["value"] for r in rows if r["method"] == "POIL (bc_weight=1)"]
    a, b = np.array(ours)[:, None], np.array(bc_returns)[None, :]
    assert table.iloc[2]["p_better"] == pytest.approx(np.mean((a > b) + 0.5 * (a == b)))
    assert table.iloc[2]["p_low"] <= table.iloc[2]["p_better"] <= table.iloc[2]["p_high"]
    lines = comparison_lines(table)
    assert lines[2] == "| method | slices | IQM [95% CI] | P(> BC) [95% CI] |"
    with pytest.raises(ConfigError, match="no reference scores"):
        poil.compare([bc_run, poil_run])  # the default metric is the normalised score


def test_plot_draws_each_method_on_its_slice(runs, tmp_path):
    poil_run, bc_run, _, _ = runs
    out = poil.plot({"BC": bc_run, "POIL": poil_run}, tmp_path / "curves.png")
    assert out == tmp_path / "curves.png" and out.stat().st_size > 1000
    fig = poil.plot([poil_run])
    (ax,) = fig.axes
    assert sorted(t.get_text() for t in ax.get_legend().get_texts()) == [
        "poil (bc_weight=0)",
        "poil (bc_weight=1)",
    ]


def test_policy_and_export_of_a_run(runs, tmp_path):
    poil_run, _, _, _ = runs
    policy = poil_run.policy(seed=1, hparams={"bc_weight": 1.0})
    assert policy.member == {"seed": 1, "hparams": {"beta": 0.2, "lam": 1.0, "lr": 3e-4}}
    file = poil_run.export(tmp_path / "p.npz", seed=1, hparams={"lam": 1.0})
    obs = np.zeros((3, policy.obs_dim), np.float32)
    np.testing.assert_allclose(poil.load_policy(file).act(obs), policy.act(obs))
    assert poil.load_run(poil_run.path).config == poil_run.config
    assert repr(poil_run).startswith(
        "Run(poil on InvertedPendulum-v5, 4 member(s), 40 steps, finished"
    )


def test_record_names_and_one_value_are_taken_and_errors_name_keywords(demo_path):
    cfg = poil.api.config("poil", demo_path, task=DEMO_TASK, lam=0.5, beta=0.3)
    assert (cfg.params.bc_weight, cfg.params.beta) == ((0.5,), (0.3,))
    assert cfg == TrainConfig.build(
        algo="poil", task=DEMO_TASK, dataset=demo_path, bc_weight=(0.5,), beta=(0.3,)
    )
    with pytest.raises(ConfigError, match=r"^poil has no parameter temperature= \(it has beta="):
        poil.api.config("poil", demo_path, task=DEMO_TASK, temperature=1.0)
    with pytest.raises(ConfigError, match=r"^steps=: expected an integer >= 1, got 0"):
        poil.api.config("bc", demo_path, task=DEMO_TASK, steps=0)
    with pytest.raises(ConfigError, match=r"^task= is required for .*demo"):
        poil.api.config("bc", demo_path)
    with pytest.raises(ConfigError, match="reading=H1ε sets tanh_eps=0.001"):
        poil.api.config("bc", demo_path, task=DEMO_TASK, tanh_eps=0.01, reading="H1ε")
    assert poil.api.config("bc", "embedded:hopper").task == "hopper"
