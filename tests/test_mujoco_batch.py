"""The batched locomotion stepper gives exactly what ``env.step`` gives."""

import gymnasium as gym
import jax
import numpy as np
import pytest

from poil.evaluate.mujoco_batch import MujocoBatch, batch_kind
from poil.evaluate.rollout import Evaluator
from poil.nets.policy import PolicySpec, init_policy
from poil.tasks import get_task

ENV_IDS = ["HalfCheetah-v5", "Hopper-v5", "Walker2d-v5"]


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("threads", [1, 2])
def test_batch_matches_env_step(env_id, threads):
    n, limit = 5, 60
    batched = [gym.make(env_id, max_episode_steps=limit) for _ in range(n)]
    plain = [gym.make(env_id, max_episode_steps=limit) for _ in range(n)]
    batch = MujocoBatch(batched, threads=threads)
    seeds = [3, 4, 5, 6, 7]
    obs = batch.reset(seeds)
    ref = np.stack([env.reset(seed=s)[0] for env, s in zip(plain, seeds, strict=True)])
    np.testing.assert_array_equal(obs, ref)
    rng = np.random.default_rng(0)
    active = np.ones(n, bool)
    ended = terminated = 0
    for _ in range(limit):
        # Large actions so that Hopper and Walker2d fall and terminate inside the limit.
        actions = rng.uniform(-1.5, 1.5, (n, plain[0].action_space.shape[0])).astype(np.float32)
        idx = np.flatnonzero(active)
        o, r, term, trunc = batch.step(actions, active)
        for k, j in enumerate(idx):
            o_ref, r_ref, term_ref, trunc_ref, _ = plain[j].step(actions[j])
            np.testing.assert_array_equal(o[k], o_ref)
            assert r[k] == pytest.approx(r_ref, rel=1e-12, abs=1e-12)
            assert (term[k], trunc[k]) == (term_ref, trunc_ref)
            if term_ref or trunc_ref:
                active[j] = False
                ended += 1
                terminated += bool(term_ref)
        if not active.any():
            break
    assert ended == n
    # The termination branch is compared too: every Hopper and Walker2d fell inside the limit,
    # HalfCheetah never terminates (all five truncated).
    if env_id == "HalfCheetah-v5":
        assert terminated == 0
    else:
        assert terminated == n
    batch.close()


def test_batch_kind_refuses_other_envs():
    assert batch_kind(gym.make("Pendulum-v1")) is None
    wrapped = gym.wrappers.ClipAction(gym.make("Hopper-v5"))
    assert batch_kind(wrapped) is None  # an unknown wrapper could change the step
    assert batch_kind(gym.make("Hopper-v5")) == "hopper"
    with pytest.raises(ValueError, match="supported kind"):
        MujocoBatch([gym.make("Pendulum-v1")])


def test_evaluator_batched_equals_env_step():
    task = get_task("hopper")
    spec = PolicySpec(11, 3, hidden=(16, 16))
    params = jax.vmap(lambda k: init_policy(k, spec))(jax.random.split(jax.random.PRNGKey(1), 2))
    fast = Evaluator(task, spec, members=2, episodes=3)
    slow = Evaluator(task, spec, members=2, episodes=3, batched=False)
    assert fast._batch is not None and slow._batch is None
    a, b = fast(params), slow(params)
    np.testing.assert_array_equal(a.lengths, b.lengths)
    np.testing.assert_allclose(a.returns, b.returns, rtol=1e-12)
    fast.close()
    slow.close()
