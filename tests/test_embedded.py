"""The embedded Hopper set: the data card matches the shipped files; the demo's code path."""

import json

import numpy as np

import poil
from poil import embedded
from poil.data.expert_files import POIL_ACTOR, load_expert
from poil.data.loaders import load_dataset
from poil.expert.config import ExpertConfig
from poil.expert.export import actor_params, export_actor
from poil.io import file_sha256
from poil.nets.policy import PolicySpec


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


def test_the_shipped_poil_actor_expert_in_the_one_policy_format(tmp_path):
    """The shipped expert is a poil-actor/1 file: its weights written as poil-policy/1 (what
    `poil expert export` writes now) act identically through load_expert, deterministic and
    sampled from a fixed seed, and poil.load_policy gives the demonstrations' actions."""
    card = embedded.card("hopper")
    assert card["files"]["expert"]["format"] == POIL_ACTOR
    config = card["expert_training"]["config"]
    cfg = ExpertConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in config.items()})
    spec = PolicySpec(11, 3, cfg.hidden, head="tanh")
    old_path = embedded.asset_dir("hopper") / card["files"]["expert"]["path"]
    new_path = export_actor(cfg, spec, actor_params(old_path, spec), tmp_path / "hopper.npz")
    old, new = load_expert(old_path), load_expert(new_path)
    demos = load_dataset("embedded:hopper")
    obs = demos.observations[:200]
    np.testing.assert_array_equal(new.mean_action(obs), old.mean_action(obs))
    for got, want in zip(
        new.sample_action(obs, np.random.default_rng(0)),
        old.sample_action(obs, np.random.default_rng(0)),
        strict=True,
    ):
        np.testing.assert_array_equal(got, want)
    policy = poil.load_policy(new_path)
    assert (policy.algo, policy.task, policy.env_id) == ("td3", "hopper", "Hopper-v5")
    np.testing.assert_allclose(policy.act(obs), demos.actions[:200], rtol=1e-4, atol=1e-4)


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
