"""The embedded Hopper set: the data card matches the shipped files; the demo's code path."""

import json

import numpy as np

from poil import embedded
from poil.data.expert_files import load_expert
from poil.data.loaders import load_dataset
from poil.io import file_sha256


def test_card_matches_the_shipped_files():
    card = embedded.card("hopper")
    for entry in card["files"].values():
        path = embedded.asset_dir("hopper") / entry["path"]
        assert file_sha256(path) == entry["sha256"], f"{path} differs from its data card"
    demos = load_dataset("embedded:hopper")
    returns = demos.episode_returns()
    ret = card["expert_return"]
    assert demos.num_episodes == ret["episodes"] == 10
    np.testing.assert_allclose(returns, ret["returns"], rtol=1e-5)
    assert abs(np.mean(returns) - ret["mean"]) < 1e-3 and abs(np.std(returns) - ret["std"]) < 1e-3
    assert ret["mean"] >= 3000, "the embedded expert must reach a return of 3000"
    markdown = (embedded.asset_dir("hopper") / "DATA_CARD.md").read_text()
    for entry in card["files"].values():
        assert entry["sha256"] in markdown and entry["command"] in markdown


def test_demonstrations_are_the_experts_deterministic_actions():
    demos = load_dataset("embedded:hopper")
    expert = load_expert("embedded:hopper")
    np.testing.assert_allclose(
        expert.mean_action(demos.observations), demos.actions, rtol=1e-5, atol=1e-5
    )
    assert json.loads(json.dumps(embedded.card("hopper")))["env_id"] == "Hopper-v5"


def test_demo_code_path_on_a_tiny_budget(tmp_path, capsys):
    from poil.demo import format_table, run_demo

    result = run_demo(
        tmp_path / "demo",
        steps=300,
        seeds=2,
        eval_every=100,
        eval_dense_every=100,
        eval_dense_window=200,
        eval_episodes=1,
        progress=False,
    )
    assert [r["method"].split()[0] for r in result["rows"]] == ["POIL", "BC"]
    assert all(np.isfinite(r["return"]["mean"]) for r in result["rows"])
    assert result["figure"].stat().st_size > 0
    table = format_table(result)
    assert "| BC |" in table and "expert (10 episodes)" in table
