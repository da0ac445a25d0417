"""poil's own experts: the TD3 and SAC updates, the online trainer, export -> collect."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from poil.data.expert_files import load_expert
from poil.data.loaders import load_dataset
from poil.expert import sac, td3
from poil.expert.export import export_actor
from poil.expert.train import ExpertConfig, export_run, train_expert
from poil.nets.policy import PolicySpec, act, init_policy
from poil.types import DataStats


@pytest.mark.parametrize("algo", [sac, td3], ids=["sac", "td3"])
def test_update_learns_a_one_step_bandit(algo):
    """Reward -(a - 0.5)^2 on one-step episodes: the deterministic action must move to 0.5."""
    spec = PolicySpec(2, 1, hidden=(32, 32), head="tanh")
    cfg = algo.Config(spec, (32, 32))
    stats = DataStats(jnp.zeros(2), jnp.ones(2), -jnp.ones(1), jnp.ones(1))
    hp = algo.Hparams(*[1e-3] * len(algo.Hparams.__dataclass_fields__))
    state = algo.init(jax.random.PRNGKey(0), cfg, hp, stats)

    def step(carry, key):
        state = carry
        k1, k2 = jax.random.split(key)
        obs = jax.random.normal(k1, (64, 2))
        a = jax.random.uniform(k2, (64, 1), minval=-1, maxval=1)
        batch = {
            "observations": obs,
            "actions": a,
            "rewards": -((a[:, 0] - 0.5) ** 2),
            "next_observations": obs,
            "terminations": jnp.ones(64),
        }
        return algo.update(cfg, state, batch, hp)

    state, metrics = jax.jit(lambda s, k: jax.lax.scan(step, s, k))(
        state, jax.random.split(jax.random.PRNGKey(1), 1500)
    )
    # TD3's actor loss is NaN on the steps it skips (policy delay): only those may be.
    finite = {k: np.isfinite(np.asarray(v)) for k, v in metrics.items()}
    assert all(f.all() for k, f in finite.items() if k != "actor_loss")
    assert finite["actor_loss"].sum() >= 1500 // getattr(cfg, "policy_delay", 1)
    actions = act(spec, state.actor, jax.random.normal(jax.random.PRNGKey(2), (32, 2)))
    assert float(jnp.mean(jnp.abs(actions - 0.5))) < 0.15


@pytest.mark.parametrize("head", ["tanh", "gauss"])
def test_exported_actor_reads_back_with_the_same_actions(tmp_path, head):
    spec = PolicySpec(4, 2, hidden=(8, 8), head=head)
    params = init_policy(
        jax.random.PRNGKey(0),
        spec,
        obs_mean=np.arange(4.0),
        obs_std=np.full(4, 2.0),
    )
    export_actor(spec, params, tmp_path / "actor.npz")
    expert = load_expert(tmp_path / "actor.npz")
    obs = np.random.default_rng(0).normal(size=(16, 4)) * 3
    np.testing.assert_allclose(
        expert.mean_action(obs),
        np.asarray(act(spec, params, jnp.asarray(obs, jnp.float32))),
        atol=1e-5,
    )


def test_td3_delays_the_actor_and_the_targets():
    """Actor and targets move on every policy_delay-th update only; the critic on every one."""
    spec = PolicySpec(2, 1, hidden=(8,), head="tanh")
    cfg = td3.Config(spec, (8,), policy_delay=2)
    stats = DataStats(jnp.zeros(2), jnp.ones(2), -jnp.ones(1), jnp.ones(1))
    state = td3.init(jax.random.PRNGKey(0), cfg, td3.Hparams(), stats)
    obs = jax.random.normal(jax.random.PRNGKey(1), (16, 2))
    batch = {
        "observations": obs,
        "actions": jnp.zeros((16, 1)),
        "rewards": jnp.ones(16),
        "next_observations": obs,
        "terminations": jnp.zeros(16),
    }
    leaves = lambda t: np.concatenate([np.ravel(x) for x in jax.tree.leaves(t)])  # noqa: E731
    update = jax.jit(td3.update, static_argnums=0)
    first, _ = update(cfg, state, batch, td3.Hparams())
    second, _ = update(cfg, first, batch, td3.Hparams())
    assert not np.allclose(leaves(first.critic), leaves(state.critic))
    np.testing.assert_array_equal(leaves(first.actor["net"]), leaves(state.actor["net"]))
    np.testing.assert_array_equal(leaves(first.target_critic), leaves(state.target_critic))
    assert not np.allclose(leaves(second.actor["net"]), leaves(first.actor["net"]))
    assert not np.allclose(leaves(second.target_actor), leaves(first.target_actor))
    assert not np.allclose(leaves(second.target_critic), leaves(first.target_critic))


@pytest.mark.parametrize("algo", ["td3", "sac"])
def test_expert_train_export_collect_round_trip(tmp_path, minari_root, algo):
    cfg = ExpertConfig(
        task="InvertedPendulum-v5",
        algo=algo,
        steps=300,
        hidden=(16, 16),
        batch_size=32,
        buffer_size=300,
        start_steps=100,
        update_every=50,
        eval_every=150,
        eval_episodes=2,
        checkpoint_every=150,
    )
    rows = train_expert(cfg, tmp_path / "expert", progress=False)
    assert [r["step"] for r in rows] == [150, 300]
    assert (tmp_path / "expert" / "curve.png").stat().st_size > 0
    last = load_expert(export_run(tmp_path / "expert", tmp_path / "last.npz", which="last"))
    assert np.isfinite(last.mean_action(np.zeros((3, 4)))).all()
    path = export_run(tmp_path / "expert", tmp_path / "actor.npz")  # the best evaluation's
    best = (tmp_path / "expert" / "best_actor.npz").read_bytes()
    assert path.read_bytes() == best
    from poil.data.collect import collect

    collect(
        str(path),
        "InvertedPendulum-v5",
        episodes=2,
        actions="mean",
        seed=0,
        dataset_id=f"test/pendulum-{algo}-v0",
        progress=False,
    )
    data = load_dataset(f"test/pendulum-{algo}-v0")
    expert = load_expert(path)
    np.testing.assert_allclose(
        data.actions, expert.mean_action(data.observations), rtol=1e-5, atol=1e-5
    )
