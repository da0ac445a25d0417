"""The batched locomotion stepper gives exactly what ``env.step`` gives, infos included."""

import gymnasium as gym
import jax
import numpy as np
import pytest

from poil.envs.batch import batched
from poil.envs.locomotion import LocomotionBatch, batch_kind
from poil.envs.tasks import get_task
from poil.evaluate.rollout import Evaluator
from poil.nets.policy import PolicySpec, init_policy

ENV_IDS = ["HalfCheetah-v5", "Hopper-v5", "Walker2d-v5"]


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("threads", [1, 2])
def test_batch_matches_env_step(env_id, threads):
    n, limit = 5, 60
    stepped = [gym.make(env_id, max_episode_steps=limit) for _ in range(n)]
    plain = [gym.make(env_id, max_episode_steps=limit) for _ in range(n)]
    batch = LocomotionBatch(stepped, threads=threads)
    seeds = [3, 4, 5, 6, 7]
    obs = batch.reset(seeds)
    resets = [env.reset(seed=s) for env, s in zip(plain, seeds, strict=True)]
    np.testing.assert_array_equal(obs, np.stack([o for o, _ in resets]))
    _, info = batch.reset_one(0, seeds[0])  # the reset info, as env.reset gives it
    assert info.keys() == resets[0][1].keys()
    for key in info:
        assert info[key] == resets[0][1][key]
    rng = np.random.default_rng(0)
    active = np.ones(n, bool)
    ended = terminated = 0
    for _ in range(limit):
        # Large actions so that Hopper and Walker2d fall and terminate inside the limit.
        actions = rng.uniform(-1.5, 1.5, (n, plain[0].action_space.shape[0])).astype(np.float32)
        idx = np.flatnonzero(active)
        o, r, term, trunc, infos = batch.step(actions, active)
        for k, j in enumerate(idx):
            o_ref, r_ref, term_ref, trunc_ref, info = plain[j].step(actions[j])
            np.testing.assert_array_equal(o[k], o_ref)
            assert r[k] == pytest.approx(r_ref, rel=1e-12, abs=1e-12)
            assert r[k] == r_ref  # to the last bit, as collection records it
            assert (term[k], trunc[k]) == (term_ref, trunc_ref)
            assert list(infos) == list(info)  # every key, in env.step's order
            for key, value in info.items():
                assert infos[key][k] == value, (env_id, key)
                assert infos[key].dtype == np.asarray(value).dtype, (env_id, key)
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
        LocomotionBatch([gym.make("Pendulum-v1")])


def test_batched_picks_the_stepper_or_none():
    """The one factory: a stepper for one supported kind, None for anything else."""
    hopper = [gym.make("Hopper-v5") for _ in range(2)]
    stepper = batched(hopper, threads=1)
    assert isinstance(stepper, LocomotionBatch) and stepper.envs == hopper
    stepper.close()
    assert batched([gym.make("Pendulum-v1")]) is None
    assert batched([gym.make("Hopper-v4")]) is None  # the v4 formulas are not the stepper's
    assert batched([gym.wrappers.ClipAction(gym.make("Hopper-v5"))]) is None
    assert batched([gym.make("Hopper-v5"), gym.make("Walker2d-v5")]) is None  # kinds mixed
    assert batched([]) is None


def test_evaluator_batched_equals_env_step():
    task = get_task("hopper")
    spec = PolicySpec(11, 3, hidden=(16, 16))
    params = jax.vmap(lambda k: init_policy(k, spec))(jax.random.split(jax.random.PRNGKey(1), 2))
    fast = Evaluator(task, spec, members=2, episodes=3)
    slow = Evaluator(task, spec, members=2, episodes=3, batched=False)
    assert isinstance(fast._batch, LocomotionBatch) and slow._batch is None
    a, b = fast(params), slow(params)
    np.testing.assert_array_equal(a.lengths, b.lengths)
    np.testing.assert_allclose(a.returns, b.returns, rtol=1e-12)
    fast.close()
    slow.close()
