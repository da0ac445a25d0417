"""A trained policy as a product: poil.load_policy, `poil export`, evaluation without the
dataset, `poil collect --expert` of an exported file (issue "A trained policy is a product")."""

from __future__ import annotations

import json
import shutil
import sys

import jax
import numpy as np
import pytest

import poil
from poil.algos import REGISTRY
from poil.cli import main
from poil.envs.tasks import get_task
from poil.policy.run_eval import load_run
from poil.training.run import train
from tests.pendulum import DEMO_TASK, tiny_config


def _observations(n: int = 6) -> np.ndarray:
    env = get_task(DEMO_TASK).make_env()
    obs = [env.reset(seed=s)[0] for s in range(n)]
    env.close()
    return np.stack(obs).astype(np.float32)


@pytest.mark.parametrize("head", ["gauss", "tanh"])
@pytest.mark.parametrize("algo", sorted(REGISTRY))
def test_load_and_export_act_as_the_checkpoint(two_demos_path, tmp_path, algo, head):
    cfg = tiny_config(
        two_demos_path,
        algo=algo,
        head=head,
        steps=20,
        chunk=20,
        eval_every=20,
        seeds=2,
        hidden=(8,),
        eval_episodes=1,
    )
    run = tmp_path / "run"
    train(cfg, run, progress=False)
    loaded = load_run(run)  # the checkpoint, rebuilt with the dataset
    params = loaded.trainer.policy_params(loaded.state)
    step = jax.jit(loaded.trainer.act_fn())
    obs = _observations()
    with pytest.warns(UserWarning, match="2 members; using member 0"):
        policy = poil.load_policy(run)
    for member in (0, 1):
        want = np.asarray(step(jax.tree.map(lambda x, m=member: x[m], params), obs, None))
        got = poil.load_policy(run, member).act(obs)
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)
        out = tmp_path / f"m{member}.npz"
        main(["export", str(run), "--out", str(out), "--member", str(member)])
        exported = poil.load_policy(out)
        np.testing.assert_allclose(exported.act(obs), want, rtol=1e-5, atol=1e-6)
        assert exported.member == loaded.members[member].__dict__
    assert policy.act(obs[0]).shape == (policy.act_dim,)
    space = get_task(DEMO_TASK).make_env().action_space
    low, high = space.low, space.high
    sampled = policy.act(obs, deterministic=False, seed=3)
    assert np.all(sampled >= low) and np.all(sampled <= high)
    np.testing.assert_array_equal(sampled, policy.act(obs, deterministic=False, seed=3))
    assert (policy.algo, policy.task, policy.obs_dim) == (algo, DEMO_TASK, obs.shape[1])


def test_a_run_needs_no_dataset_after_training(two_demos_path, tmp_path, capsys):
    data = tmp_path / "data.npz"
    shutil.copy(two_demos_path, data)
    run = tmp_path / "run"
    train(tiny_config(str(data), steps=40, eval_every=20), run, progress=False)
    data.unlink()
    main(["eval", "--run", str(run), "--episodes", "2", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert out["step"] == 40 and len(out["members"]) == 2
    main(["eval", "--run", str(run), "--episodes", "2", "--which", "best"])
    table = capsys.readouterr().out
    assert "best policies" in table and "| beta=0.2, bc_weight=0, lr=0.0003 | 2 |" in table
    best = json.loads((run / "summary.json").read_text())["members"]
    meta = poil.load_policy(run, 0, which="best")
    assert meta.step == best[0]["best_step"]  # the step of the member's best evaluation
    main(["export", str(run), "--out", str(tmp_path / "p.npz"), "--seed", "1"])
    capsys.readouterr()
    with pytest.raises(SystemExit):  # the expert exporter sends a train run to `poil export`
        main(["expert", "export", str(run), "--out", str(tmp_path / "e.npz")])
    assert "use `poil export" in capsys.readouterr().err
    main(["eval", "--policy", str(tmp_path / "p.npz"), "--episodes", "3", "--stochastic", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert out["members"][0]["seed"] == 1 and not out["deterministic"]


def test_collect_rolls_out_an_exported_policy(two_demos_path, tmp_path, capsys, monkeypatch):
    import minari

    run = tmp_path / "run"
    train(tiny_config(two_demos_path, steps=20, chunk=20, eval_every=20), run, progress=False)
    file = tmp_path / "policy.npz"
    main(["export", str(run), "--out", str(file)])
    with monkeypatch.context() as m:  # `poil collect` reads the file without poil.policy
        m.setitem(sys.modules, "poil.policy", None)
        main(
            [
                "collect",
                "--expert",
                str(file),
                "--task",
                DEMO_TASK,
                "--episodes",
                "2",
                "--out",
                "test/p-v0",
                "--root",
                str(tmp_path / "minari"),
            ]
        )
    capsys.readouterr()
    ds = minari.MinariDataset(tmp_path / "minari" / "test" / "p-v0" / "data")
    policy = poil.load_policy(file)
    episodes = list(ds.iterate_episodes())
    assert len(episodes) == 2 and all(len(ep.actions) > 0 for ep in episodes)
    for ep in episodes:
        np.testing.assert_allclose(ep.actions, policy.act(ep.observations[:-1]), atol=1e-5)


def test_stochastic_evaluation_draws_fresh_noise_at_every_step(two_demos_path, tmp_path):
    """Sampled actions give another evaluation than the deterministic ones, the same one again
    from the same evaluation seed (the noise comes from explicit keys)."""
    from poil.policy import evaluate_policies

    run = tmp_path / "run"
    train(
        tiny_config(two_demos_path, steps=20, chunk=20, eval_every=20, seeds=1), run, progress=False
    )
    mean = evaluate_policies(run, 4)["members"][0]
    one = evaluate_policies(run, 4, deterministic=False)["members"][0]
    two = evaluate_policies(run, 4, deterministic=False)["members"][0]
    assert one == two  # same evaluation seed, same noise
    assert one["return_mean"] != mean["return_mean"] or one["length_mean"] != mean["length_mean"]


def test_the_evaluator_hands_the_policy_a_fresh_key_at_every_step():
    """Through the evaluator's policy seam: a stochastic evaluation gives each member a key of
    its own at every environment step, the same sequence again from the same key; a
    deterministic one needs none fresh."""
    import jax.numpy as jnp

    from poil.evaluate.rollout import Evaluator
    from poil.nets.policy import PolicySpec

    task = get_task(DEMO_TASK)
    env = task.make_env()
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    env.close()

    def keys_seen(deterministic: bool, key: jax.Array) -> list[bytes]:
        seen: list[bytes] = []

        def policy(params, obs, k):
            jax.debug.callback(lambda k: seen.append(np.asarray(k).tobytes()), k)
            return jnp.zeros(obs.shape[:-1] + (act_dim,))

        spec = PolicySpec(obs_dim, act_dim, hidden=(4,))
        evaluator = Evaluator(
            task,
            spec,
            members=2,
            episodes=1,
            deterministic=deterministic,
            policy=policy,
            batched=False,
        )
        result = evaluator(jnp.zeros(2), key)
        evaluator.close()
        assert len(seen) == 2 * int(result.lengths.max())  # one key per member per step
        return seen

    fresh = keys_seen(False, jax.random.PRNGKey(3))
    assert len(set(fresh)) == len(fresh) > 2  # never the same key twice
    assert keys_seen(False, jax.random.PRNGKey(3)) == fresh
    assert keys_seen(False, jax.random.PRNGKey(4)) != fresh
    assert len(set(keys_seen(True, jax.random.PRNGKey(3)))) == 2  # one per member, kept
