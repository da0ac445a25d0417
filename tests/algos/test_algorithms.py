"""One contract over every registered algorithm, and each loss against hand-computed numbers."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.stats import norm

from poil import losses
from poil.algos import REGISTRY
from poil.algos.preference import _log_box_prob, log_odds
from poil.nets.policy import PolicySpec
from poil.training.checkpoint import load_checkpoint, save_checkpoint
from poil.training.loop import Trainer
from poil.types import DataStats

SPEC = PolicySpec(5, 3, hidden=(16, 16))
STATS = DataStats(jnp.zeros(5), jnp.ones(5), -jnp.ones(3), jnp.ones(3))
OPTIONS = {"dpo": {"ref_steps": 2}}  # so that the contract exercises the DPO phase too


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(50, 5)).astype(np.float32)
    return {
        "observations": obs,
        "actions": np.clip(obs[:, :3], -1, 1).astype(np.float32),
        "next_observations": np.roll(obs, -1, axis=0),
        "terminations": (np.arange(50) % 10 == 9).astype(np.float32),
    }


def trainer(name, data):
    algo = REGISTRY[name]
    cfg = algo.make_config(SPEC, **OPTIONS.get(name, {}))
    return Trainer(algo, cfg, [algo.default_hparams()] * 2, [0, 1], data, STATS, batch_size=8)


def host(tree):
    return [np.asarray(x) for x in jax.tree.leaves(tree)]


@pytest.mark.parametrize("name", sorted(REGISTRY))
def test_algorithm_contract(name, data, tmp_path):
    t = trainer(name, data)
    init = t.init()
    before = host(t.policy_params(init)["net"])
    state, metrics = t.run(init, 4)
    # finite metrics, one per member; parameters moved
    assert metrics and all(v.shape == (2,) and np.isfinite(v).all() for v in metrics.values())
    after = host(t.policy_params(state)["net"])
    assert any(not np.allclose(b, a) for b, a in zip(before, after, strict=True))
    # act: shapes and bounds, per member
    params = t.policy_params(state)
    obs = jnp.asarray(data["observations"][:7])
    policy = t.act_fn()
    actions = jax.vmap(lambda p: policy(p, obs, None))(params)
    assert actions.shape == (2, 7, 3) and bool(jnp.all(jnp.abs(actions) <= 1.0))
    # save -> load -> identical actions
    save_checkpoint(tmp_path / "c.npz", state, {"step": 4})
    loaded, meta = load_checkpoint(tmp_path / "c.npz", t.init())
    assert meta == {"step": 4}
    again = jax.vmap(lambda p: policy(p, obs, None))(t.policy_params(loaded))
    np.testing.assert_array_equal(np.asarray(actions), np.asarray(again))
    # determinism: a fresh trainer with the same seeds gives the same numbers
    t2 = trainer(name, data)
    state2, metrics2 = t2.run(t2.init(), 4)
    for a, b in zip(host(state), host(state2), strict=True):
        np.testing.assert_array_equal(a, b)


def test_dpo_freezes_reference_after_pretraining(data):
    t = trainer("dpo", data)
    state, _ = t.run(t.init(), 2)
    frozen = host(state.algo_state.ref_params["net"])
    for a, b in zip(frozen, host(state.algo_state.policy.params["net"]), strict=True):
        np.testing.assert_array_equal(a, b)
    state, _ = t.run(state, 3)
    for a, b in zip(frozen, host(state.algo_state.ref_params["net"]), strict=True):
        np.testing.assert_array_equal(a, b)
    moved = host(state.algo_state.policy.params["net"])
    assert any(not np.allclose(a, b) for a, b in zip(frozen, moved, strict=True))


def ls(x):
    return -math.log1p(math.exp(-x))


LE, LA = jnp.array([2.0, -1.0]), jnp.array([1.0, 0.5])


def test_simpo_loss():
    got = losses.simpo_loss(LE, LA, beta=2.0, margin=0.5, dims=4)
    want = -(ls(2.0 * 1.0 / 4 - 0.5) + ls(2.0 * -1.5 / 4 - 0.5)) / 2
    assert float(got) == pytest.approx(want, rel=1e-6)


def test_slic_hf_loss():
    got = losses.slic_hf_loss(LE, LA, margin=1.0, lam=0.5)
    want = (max(0, 1 - 2 + 1) + max(0, 1 + 1 + 0.5)) / 2 + 0.5 * -(2.0 - 1.0) / 2
    assert float(got) == pytest.approx(want, rel=1e-6)


def test_rrhf_loss():
    got = losses.rrhf_loss(LE, LA, lam=1.0, dims=2)
    want = (0 + (0.5 + 1.0) / 2) / 2 + -(2.0 - 1.0) / 2
    assert float(got) == pytest.approx(want, rel=1e-6)


def test_orpo_loss():
    got = losses.orpo_loss(LE, jnp.array([0.3, -0.2]), jnp.array([-0.1, 0.4]), lam=0.1)
    want = -(2.0 - 1.0) / 2 - 0.1 * (ls(0.4) + ls(-0.6)) / 2
    assert float(got) == pytest.approx(want, rel=1e-6)


def test_dpo_loss():
    got = losses.dpo_loss(LE, LA, jnp.array([1.0, 0.0]), jnp.array([0.0, 0.0]), beta=0.5, lam=0.0)
    want = -(ls(0.5 * ((2 - 1) - (1 - 0))) + ls(0.5 * ((-1 - 0) - (0.5 - 0)))) / 2
    assert float(got) == pytest.approx(want, rel=1e-6)


def test_the_gauss_heads_sample_entropy_averages_to_the_closed_form():
    """With the gauss head the sample-based entropy averages to the closed form."""
    from poil.nets.policy import latent_log_prob, sample_latent

    mean, log_std = jnp.zeros((20000, 2)), jnp.log(jnp.array([[0.5, 2.0]])) * jnp.ones((20000, 2))
    u = sample_latent(mean, log_std, jax.random.PRNGKey(0))
    estimate = -float(jnp.mean(latent_log_prob(SPEC, mean, log_std, u)))
    exact = sum(0.5 * math.log(2 * math.pi * math.e * s**2) for s in (0.5, 2.0))
    assert estimate == pytest.approx(exact, abs=0.03)


def test_a_bc_ent_update_minimises_bc_minus_alpha_times_the_policys_entropy(data):
    """One ``bc_ent`` update on the Gaussian head: the loss it minimises is BC's negative
    log-likelihood minus α times its entropy estimate, and that estimate is the policy's
    entropy at the batch's states (the closed form, to sampling error)."""
    from poil.algos import bc
    from poil.algos.base import init_policy_state
    from poil.nets.policy import distribution

    rng = np.random.default_rng(1)
    obs = jnp.asarray(rng.normal(size=(4000, 5)), jnp.float32)
    batch = {"observations": obs, "actions": jnp.clip(obs[:, :3], -1, 1)}
    cfg = bc.Config(SPEC)
    state = init_policy_state(jax.random.PRNGKey(0), SPEC, STATS)
    alpha = 0.3
    _, metrics = bc.update_entropy(cfg, state, batch, bc.EntropyHparams(entropy_weight=alpha))
    loss, logp_expert, entropy = (float(metrics[k]) for k in ("loss", "logp_expert", "entropy"))
    assert loss == pytest.approx(-logp_expert - alpha * entropy, rel=1e-6)
    _, log_std = distribution(SPEC, state.params, obs)
    exact = float(jnp.mean(jnp.sum(0.5 * jnp.log(2 * jnp.pi * jnp.e) + log_std, axis=-1)))
    assert entropy == pytest.approx(exact, abs=0.05)
    # α = 0 is BC's loss on the same batch.
    _, plain = bc.update_entropy(cfg, state, batch, bc.EntropyHparams(entropy_weight=0.0))
    _, bc_metrics = bc.update_nll(cfg, state, batch, bc.Hparams())
    assert float(plain["loss"]) == pytest.approx(float(bc_metrics["loss"]), rel=1e-6)


def test_box_probability_and_odds():
    mean, log_std = jnp.array([0.0, 3.0, -3.0]), jnp.log(jnp.array([1.0, 0.1, 0.1]))
    lo, hi = jnp.array([-0.5, 0.9, -0.2]), jnp.array([0.5, 1.0, 0.2])

    def log_diff(hi_z, lo_z):  # log(Phi(hi_z) - Phi(lo_z)) in float64, valid in the far tails
        return norm.logcdf(hi_z) + np.log1p(-np.exp(norm.logcdf(lo_z) - norm.logcdf(hi_z)))

    want = np.array([log_diff(0.5, -0.5), log_diff(-20, -21), log_diff(-28, -32)])
    got = np.asarray(_log_box_prob(mean, log_std, lo, hi))
    np.testing.assert_allclose(got[:1], want[:1], rtol=1e-5)
    assert np.isfinite(got).all() and (got < 0).all()
    np.testing.assert_allclose(got[1:], want[1:], rtol=1e-3)
    spec = PolicySpec(1, 1, head="gauss")
    odds = log_odds(spec, jnp.zeros((1, 1)), jnp.zeros((1, 1)), jnp.zeros((1, 1)), 0.5)
    p = norm.cdf(0.5) - norm.cdf(-0.5)
    assert float(odds[0]) == pytest.approx(math.log(p / (1 - p)), rel=1e-5)


def test_pearson_conjugate_hand_values():
    from poil.algos.odice import pearson_conjugate

    # x = 2: w = 2, f* = 4 - 1 = 3;  x = -4: w = 0, f* = -1;  x = 0: w = 1, f* = 0
    got = pearson_conjugate(jnp.array([2.0, -4.0, 0.0]))
    np.testing.assert_allclose(np.asarray(got), [3.0, -1.0, 0.0], atol=1e-6)


def test_orthogonal_combination_against_direct_projection():
    from poil.algos.odice import orthogonal_combination

    rng = np.random.default_rng(0)
    g_f, g_b = rng.normal(size=50), rng.normal(size=50)
    got = np.asarray(orthogonal_combination(jnp.asarray(g_f), jnp.asarray(g_b)))
    normal_part = g_b - (g_f @ g_b) / (g_f @ g_f) * g_f  # component of gB orthogonal to gF
    np.testing.assert_allclose(got, g_f + normal_part, rtol=1e-5, atol=1e-6)
    assert abs((got - g_f) @ g_f) < 1e-4  # what is added to gF is orthogonal to it
    # a zero forward gradient leaves the backward gradient unchanged
    np.testing.assert_allclose(
        np.asarray(orthogonal_combination(jnp.zeros(50), jnp.asarray(g_b))), g_b, rtol=1e-6
    )


def test_iq_chi2_loss():
    q, v, y = jnp.array([1.0, 3.0]), jnp.array([0.5, 0.0]), jnp.array([0.0, 1.0])
    r_hat = np.array([1.0, 2.0])
    want = -r_hat.mean() + np.mean([0.5 - 0.0, 0.0 - 1.0]) + 0.5 * np.mean(r_hat**2)
    assert float(losses.iq_chi2_loss(q, v, y)) == pytest.approx(want, rel=1e-6)


def test_valuedice_pieces_against_hand_computation():
    from poil.algos.valuedice import orthogonal_regulariser, weighted_log_mean_exp

    x, w = jnp.array([0.0, 1.0, 5.0]), jnp.array([1.0, 1.0, 0.0])
    assert float(weighted_log_mean_exp(x, w)) == pytest.approx(math.log((1 + math.e) / 2), rel=1e-6)
    kernel = jnp.array([[1.0, 2.0], [0.0, 1.0]])  # W^T W = [[1, 2], [2, 5]]
    assert float(orthogonal_regulariser({"dense_0": {"kernel": kernel}})) == pytest.approx(8.0)


def test_odice_value_step_equals_three_separate_gradients():
    """The shared-forward VJP in odice.update gives the gradients of the three losses as the
    official code takes them (three separate backward passes), combined orthogonally."""

    from poil.algos import odice
    from poil.types import DataStats

    spec = PolicySpec(3, 2, hidden=(8,))
    cfg = odice.Config(spec, value_hidden=(8,))
    hp = odice.Hparams()
    stats = DataStats(jnp.zeros(3), jnp.ones(3), -jnp.ones(2), jnp.ones(2))
    state = odice.init(jax.random.PRNGKey(0), cfg, hp, stats)
    rng = np.random.default_rng(1)
    batch = {
        "observations": jnp.asarray(rng.normal(size=(16, 3)), jnp.float32),
        "next_observations": jnp.asarray(rng.normal(size=(16, 3)), jnp.float32),
        "actions": jnp.asarray(rng.uniform(-1, 1, (16, 2)), jnp.float32),
        "terminations": jnp.asarray(rng.uniform(size=16) < 0.2, jnp.float32),
    }
    # Both sides jitted: run op by op, the hundreds of small ops cost a minute of dispatch.
    new, _ = jax.jit(odice.update, static_argnums=0)(cfg, state, batch, hp)
    want = jax.jit(_odice_value_step_by_three_gradients, static_argnums=0)(cfg, hp, state, batch)
    for x, y in zip(jax.tree.leaves(new.value), jax.tree.leaves(want), strict=True):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-5, atol=1e-7)


def _odice_value_step_by_three_gradients(cfg, hp, state, batch):
    from jax.flatten_util import ravel_pytree

    from poil.algos import odice
    from poil.nets.optim import ADAM, adam_step
    from poil.nets.policy import normalize_obs

    norm = normalize_obs(state.policy, batch["observations"])
    norm_next = normalize_obs(state.policy, batch["next_observations"])
    disc = cfg.gamma * (1.0 - batch["terminations"])
    v_bar = odice._values(cfg, state.target_value, norm)
    v_bar_next = odice._values(cfg, state.target_value, norm_next)
    flat, unravel = ravel_pytree(state.value)
    f_star = odice.pearson_conjugate

    def values(theta, obs):
        return odice._values(cfg, unravel(theta), obs)

    g_f = jax.grad(
        lambda t: hp.residual_weight * jnp.mean(f_star(disc * v_bar_next - values(t, norm)))
    )(flat)
    g_b = jax.grad(
        lambda t: (
            hp.residual_weight
            * hp.backward_weight
            * jnp.mean(f_star(disc * values(t, norm_next) - v_bar))
        )
    )(flat)
    g_v = jax.grad(lambda t: (1.0 - hp.residual_weight) * jnp.mean(values(t, norm)))(flat)
    c = (g_f @ g_b) / (g_f @ g_f)
    grad = unravel(g_v + g_f + (g_b - c * g_f))
    return adam_step(state.value, grad, ADAM.init(state.value), hp.lr)[0]


def test_poil_with_the_negative_stopped_is_bc_weighted_by_its_sigmoid(data):
    """negative_grad='stop': POIL λ=0's gradient is -mean(β σ(-β m) ∇ log π(a_E|s)) with the
    weights held fixed, which 'detach' (the sample alone stopped) is not."""
    from poil.algos import poil
    from poil.algos.base import init_policy_state

    spec = PolicySpec(5, 3, hidden=(16, 16), head="tanh")
    params = init_policy_state(jax.random.PRNGKey(0), spec, STATS).params
    batch = {k: jnp.asarray(v[:16]) for k, v in data.items()}
    key, beta = jax.random.PRNGKey(1), 0.7

    def grad_of(negative_grad):
        cfg = poil.Config(spec, negative_grad=negative_grad)

        def loss(net):
            lp_e, lp_a, _ = poil.log_probs(cfg, {**params, "net": net}, batch, key)
            return losses.poil_loss(lp_e, lp_a, beta=beta, lam=0.0)

        return jax.grad(loss)(params["net"])

    cfg = poil.Config(spec, negative_grad="stop")
    lp_e, lp_a, _ = poil.log_probs(cfg, params, batch, key)
    weights = beta * jax.nn.sigmoid(-beta * (lp_e - lp_a))
    assert float(jnp.std(weights)) > 0.01  # the weights do differ between pairs

    def weighted_nll(net):
        lp, _, _ = poil.log_probs(cfg, {**params, "net": net}, batch, key)
        return -jnp.mean(jax.lax.stop_gradient(weights) * lp)

    expected = host(jax.grad(weighted_nll)(params["net"]))
    stopped, detached = host(grad_of("stop")), host(grad_of("detach"))
    for got, want in zip(stopped, expected, strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-7)
    assert max(float(np.max(np.abs(d - w))) for d, w in zip(detached, expected, strict=True)) > 1e-4
