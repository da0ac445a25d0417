"""poil's own experts: the TD3 and SAC updates, the online trainer, export -> collect; the
export's poil-policy/1 file, and poil-actor/1 files of before, read with the same actions."""

import io
import json
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import poil
from poil.cli import main
from poil.data.collect import collect, collect_npz
from poil.data.expert_files import POIL_ACTOR, load_expert
from poil.data.loaders import load_dataset, load_npz
from poil.data.policy_file import EXPERT_TRAINER, FORMAT, read_policies
from poil.expert import sac, td3
from poil.expert.export import actor_params, export_actor
from poil.expert.train import BEST_ACTOR, ExpertConfig, export_run, train_expert
from poil.nets.policy import PolicySpec, act, init_policy
from poil.types import DataStats


def write_poil_actor(spec: PolicySpec, params: dict, path: Path) -> Path:
    """A ``poil-actor/1`` file as ``poil expert export`` wrote it before it wrote
    ``poil-policy/1`` (the old writer, kept here only to make such files)."""
    params = jax.tree.map(np.asarray, params)
    net = params["net"]
    names = sorted(net, key=lambda k: int(k.rsplit("_", 1)[1]))
    arrays = {}
    for i, name in enumerate(names):
        W, b = net[name]["kernel"].astype(np.float32), net[name]["bias"].astype(np.float32)
        if i == len(names) - 1:
            A = spec.act_dim
            arrays["W_logstd"], arrays["b_logstd"] = W[:, A:], b[A:]
            W, b = W[:, :A], b[:A]
        arrays[f"W{i}"], arrays[f"b{i}"] = W, b
    arrays.update(
        format=np.asarray(POIL_ACTOR),
        head=np.asarray(spec.head),
        n_layers=np.asarray(len(names)),
        hidden_activation=np.asarray("relu"),
        log_std_min=np.asarray(spec.log_std_min),
        log_std_max=np.asarray(spec.log_std_max),
        obs_mean=params["obs_mean"].astype(np.float64),
        obs_std=params["obs_std"].astype(np.float64),
        action_low=params["action_low"].astype(np.float32),
        action_high=params["action_high"].astype(np.float32),
    )
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    path.write_bytes(buf.getvalue())
    return path


def tiny_actor(head: str, hidden=(8, 8)) -> tuple[ExpertConfig, PolicySpec, dict]:
    """A random actor with bounds and statistics that exercise the rescaling: (its run's config,
    its spec, its parameters). A gauss head's bounds are 2 wide (poil-actor/1's rule)."""
    spec = PolicySpec(4, 2, hidden=hidden, head=head)
    low, high = (np.array([-2.0, -1.0]), np.array([2.0, 3.0]))
    if head == "gauss":
        low, high = np.array([-1.0, 0.0]), np.array([1.0, 2.0])
    params = init_policy(
        jax.random.PRNGKey(0),
        spec,
        obs_mean=np.arange(4.0),
        obs_std=np.full(4, 2.0),
        action_low=low,
        action_high=high,
    )
    # the log-std half of the last layer, moved off its initial values so sampling shows it
    last = params["net"][f"dense_{len(hidden)}"]
    last["bias"] = last["bias"].at[2:].set(jnp.array([-1.0, 0.5]))
    return ExpertConfig(task="hopper", algo="sac", hidden=hidden, seed=3), spec, params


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
    """One poil-policy/1 member with the expert run's record; load_expert (numpy) and
    poil.load_policy (JAX) act as the actor did."""
    cfg, spec, params = tiny_actor(head)
    path = export_actor(cfg, spec, params, tmp_path / "actor.npz", which="best", step=7)
    stacked, meta = read_policies(path)
    assert (meta["algo"], meta["trained_by"], meta["task"]) == ("sac", EXPERT_TRAINER, "hopper")
    assert meta["members"] == [{"seed": 3, "hparams": {}}] and meta["steps"] == [7]
    assert meta["policy"]["head"] == head and meta["config"]["hidden"] == [8, 8]
    assert jax.tree.leaves(stacked)[0].shape[0] == 1  # one member
    obs = np.random.default_rng(0).normal(size=(16, 4)) * 3
    want = np.asarray(act(spec, params, jnp.asarray(obs, jnp.float32)))
    expert = load_expert(path)
    assert expert.kind == FORMAT
    np.testing.assert_allclose(expert.mean_action(obs), want, atol=1e-5)
    policy = poil.load_policy(path)
    assert (policy.algo, policy.which, policy.step, policy.member["seed"]) == ("sac", "best", 7, 3)
    np.testing.assert_allclose(policy.act(obs), want, rtol=1e-5, atol=1e-6)
    sampled = policy.act(obs, deterministic=False, seed=1)
    np.testing.assert_array_equal(sampled, policy.act(obs, deterministic=False, seed=1))
    assert np.all(sampled >= params["action_low"]) and np.all(sampled <= params["action_high"])


@pytest.mark.parametrize("head", ["tanh", "gauss"])
def test_a_poil_actor_file_of_before_reads_and_exports_with_the_same_actions(tmp_path, head):
    """A poil-actor/1 file (the old writer's layout) still loads and acts as the actor did; the
    same weights exported as poil-policy/1 give identical actions through load_expert, the
    deterministic ones and the ones sampled from a fixed seed; actor_params reads the weights
    back exactly."""
    cfg, spec, params = tiny_actor(head)
    old = load_expert(write_poil_actor(spec, params, tmp_path / "old.npz"))
    assert old.kind == POIL_ACTOR
    obs = np.random.default_rng(0).normal(size=(16, 4)) * 3
    want = np.asarray(act(spec, params, jnp.asarray(obs, jnp.float32)))
    np.testing.assert_allclose(old.mean_action(obs), want, atol=1e-5)
    back = actor_params(tmp_path / "old.npz", spec)
    jax.tree.map(np.testing.assert_array_equal, back, jax.tree.map(np.asarray, params))
    for weights, name in ((params, "new.npz"), (back, "converted.npz")):
        new = load_expert(export_actor(cfg, spec, weights, tmp_path / name))
        np.testing.assert_array_equal(new.mean_action(obs), old.mean_action(obs))
        for got, expected in zip(
            new.sample_action(obs, np.random.default_rng(5)),
            old.sample_action(obs, np.random.default_rng(5)),
            strict=True,
        ):
            np.testing.assert_array_equal(got, expected)


def test_data_reads_a_policy_file_without_poil_policy(tmp_path, monkeypatch):
    """No registration on import: the data layer reads poil-policy/1 on its own (an import of
    poil.policy would fail here)."""
    cfg, spec, params = tiny_actor("tanh")
    path = export_actor(cfg, spec, params, tmp_path / "actor.npz")
    monkeypatch.setitem(sys.modules, "poil.policy", None)
    assert load_expert(path).kind == FORMAT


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
def test_expert_train_export_collect_round_trip(tmp_path, minari_root, algo, capsys):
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
    last_path = export_run(tmp_path / "expert", tmp_path / "last.npz", which="last")
    last = load_expert(last_path)
    assert np.isfinite(last.mean_action(np.zeros((3, 4)))).all()
    assert read_policies(last_path)[1]["steps"] == [300]
    path = export_run(tmp_path / "expert", tmp_path / "actor.npz")  # the best evaluation's
    best = (tmp_path / "expert" / BEST_ACTOR).read_bytes()
    assert path.read_bytes() == best
    _, meta = read_policies(path)
    best_row = max(rows[::-1], key=lambda r: r["return_mean"])  # the last of equal ones
    assert (meta["which"], meta["steps"], meta["algo"]) == ("best", [best_row["step"]], algo)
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
    # `poil eval --policy` and poil.load_policy read the export
    main(["eval", "--policy", str(path), "--episodes", "1", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert (out["algo"], out["which"], out["members"][0]["seed"]) == (algo, "best", 0)
    np.testing.assert_allclose(
        poil.load_policy(path).act(data.observations), data.actions, rtol=1e-5, atol=1e-5
    )
    # A run trained before kept its best actor as poil-actor/1: exported now, the same weights
    # in poil-policy/1, and `poil collect` of either gives the same dataset (same returns).
    params, _ = read_policies(path)
    actor = jax.tree.map(lambda x: x[0], params)
    old = write_poil_actor(load_policy_spec(path), actor, tmp_path / "expert" / BEST_ACTOR)
    converted = export_run(tmp_path / "expert", tmp_path / "converted.npz")
    assert read_policies(converted)[1]["steps"] == meta["steps"]
    for actions in ("mean", "sample"):
        sets = {}
        for name, file in (("old", old), ("new", path), ("converted", converted)):
            out_file = collect_npz(
                str(file),
                "InvertedPendulum-v5",
                tmp_path / f"{name}-{actions}.npz",
                episodes=2,
                actions=actions,
                seed=0,
                progress=False,
            )
            sets[name] = load_npz(out_file)
        want = sets["old"]
        for got in (sets["new"], sets["converted"]):
            np.testing.assert_array_equal(got.episode_returns(), want.episode_returns())
            for field in ("observations", "actions", "rewards"):
                np.testing.assert_array_equal(getattr(got, field), getattr(want, field))


def load_policy_spec(path: Path) -> PolicySpec:
    """The actor's PolicySpec recorded in an expert export."""
    record = read_policies(path)[1]["policy"]
    return PolicySpec(**{k: tuple(v) if isinstance(v, list) else v for k, v in record.items()})
