"""The critic updates of IQ-Learn, SAC and TD3, pinned to the numbers of the code before their
critic pieces moved to ``poil.nets.critics``."""

from dataclasses import fields

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from poil.algos import iq_learn
from poil.expert import sac, td3
from poil.nets.critics import CriticConfig, first_critic, init_critics, min_q, q_value, td_target
from poil.nets.policy import PolicySpec
from poil.types import DataStats

SPEC = PolicySpec(3, 2, hidden=(8, 8), head="tanh")
STATS = DataStats(
    jnp.array([0.5, -1.0, 0.0]), jnp.array([2.0, 0.5, 1.0]), -jnp.ones(2), jnp.ones(2)
)
STEPS = 4  # TD3's actor and targets move on every second update: two of each


def batch() -> dict[str, jnp.ndarray]:
    k_obs, k_next, k_act, k_rew = jax.random.split(jax.random.PRNGKey(7), 4)
    return {
        "observations": jax.random.normal(k_obs, (16, 3)),
        "actions": jax.random.uniform(k_act, (16, 2), minval=-1.0, maxval=1.0),
        "rewards": jax.random.normal(k_rew, (16,)),
        "next_observations": jax.random.normal(k_next, (16, 3)),
        "terminations": (jnp.arange(16) % 5 == 4).astype(jnp.float32),
    }


def run(algo, cfg) -> dict[str, float]:
    """Float64 sums of every learned part of the state after STEPS updates, and the last metrics."""
    hp = algo.Hparams()
    state = algo.init(jax.random.PRNGKey(3), cfg, hp, STATS)
    update = jax.jit(algo.update, static_argnums=0)
    for _ in range(STEPS):
        state, metrics = update(cfg, state, batch(), hp)
    sums = {
        f.name: sum(
            float(np.sum(np.asarray(x, np.float64)))
            for x in jax.tree.leaves(getattr(state, f.name))
        )
        for f in fields(state)
        if f.name not in ("key", "step")
    }
    return sums | {k: float(v) for k, v in metrics.items()}


CASES = {
    "iq_learn": (iq_learn, iq_learn.Config(SPEC, (8, 8))),
    "sac": (sac, sac.Config(SPEC, (8, 8))),
    "td3": (td3, td3.Config(SPEC, (8, 8))),
}

# What run() gave with the code before the critics moved to poil.nets.critics (main at a8348cf,
# each update's own target, loss and Adam step inline); the refactor reproduced them bit for bit.
BEFORE = {
    "iq_learn": {
        "policy": 1.327825820651924,
        "critic": -1.6169711810653098,
        "target_critic": -1.6208422188028635,
        "policy_opt": 3.705468805457342,
        "critic_opt": 52890.70418579558,
        "critic_loss": 316.287353515625,
        "entropy": -1.7390514612197876,
        "implied_reward": -4.772933483123779,
        "loss": 8.862942695617676,
        "q_expert": -10.412565231323242,
    },
    "sac": {
        "actor": 1.3210247402166715,
        "critic": 1.9702024087919199,
        "target_critic": 1.991933548909401,
        "log_alpha": -0.0010873338906094432,
        "actor_opt": 10.744492394294177,
        "critic_opt": 9.103520616825762,
        "alpha_opt": 4.40115898149088,
        "actor_loss": 0.713817834854126,
        "alpha": 0.9991680979728699,
        "critic_loss": 29.722747802734375,
        "entropy": -0.8672215342521667,
        "q_mean": 0.44224295020103455,
    },
    "td3": {
        "actor": 1.3285999248037115,
        "target_actor": 1.3274049299552644,
        "critic": 1.910797173564788,
        "target_critic": 1.9916739357677216,
        "actor_opt": 1.967675508129273,
        "critic_opt": 11.257853998972642,
        "actor_loss": -0.13589788973331451,
        "critic_loss": 1.8064872026443481,
        "q_mean": 0.43755120038986206,
    },
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_updates_give_the_numbers_of_the_code_before_the_shared_critics(name):
    algo, cfg = CASES[name]
    # 1e-6: room for XLA to reorder a sum on another CPU; on this one they are equal.
    assert run(algo, cfg) == pytest.approx(BEFORE[name], rel=1e-6, abs=1e-7)


def test_clipped_double_q_target_by_hand():
    """min over the twins, then y = r + gamma (1 - terminated) V(s'), against numbers by hand."""
    second = lambda params: jax.tree.map(lambda p: p[1], params)  # noqa: E731
    cfg = CriticConfig(SPEC, (4,))
    net = cfg.critic
    params, target, _ = init_critics(cfg, jax.random.PRNGKey(0))
    obs, action = jnp.ones((5, 3)), jnp.full((5, 2), 0.5)
    x = jnp.concatenate([obs, action], -1)
    q1, q2 = (net.apply({"params": p}, x)[:, 0] for p in (first_critic(params), second(params)))
    np.testing.assert_array_equal(q_value(net, first_critic(params), obs, action), q1)
    # rtol: the twins' stacked (vmapped) matmul may round differently from one alone.
    np.testing.assert_allclose(min_q(net, params, obs, action), np.minimum(q1, q2), rtol=1e-6)
    jax.tree.map(np.testing.assert_array_equal, target, params)
    y = td_target(jnp.array([2.0, 4.0]), jnp.array([0.0, 1.0]), 0.5, jnp.array([1.0, 1.0]))
    np.testing.assert_array_equal(y, [2.0, 1.0])
