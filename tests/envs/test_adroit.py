"""The batched Adroit stepper gives exactly what ``env.step`` gives, to the last bit, infos
included."""

import gymnasium as gym
import jax
import numpy as np
import pytest

from poil.data.expert_files import load_expert
from poil.envs.adroit import AdroitBatch, batch_kind
from poil.envs.batch import batched
from poil.envs.tasks import get_task
from poil.evaluate.rollout import Evaluator
from poil.nets.policy import PolicySpec, init_policy
from tests import ROOT

TASKS = ["door", "hammer", "pen", "relocate"]
EXPERTS = ROOT.parent / "shared" / "experts" / "adroit"


def _compare(
    task_name: str, act, n: int = 3, perturb=None, threads: int = 1, successes: list | None = None
) -> int:
    """Step ``n`` environments through the batch and ``n`` through ``env.step`` with the same
    actions (``act(j, obs)``) until every episode ends; returns how many terminated.
    ``successes``: gets, per episode, whether ``env.step``'s info ever said "success" (the
    batch's infos say the same at every step)."""
    task = get_task(task_name)
    stepped = [task.make_env() for _ in range(n)]
    plain = [task.make_env() for _ in range(n)]
    batch = AdroitBatch(stepped, threads=threads)
    seeds = [11 + j for j in range(n)]
    obs = batch.reset(seeds)
    ref = np.stack([env.reset(seed=s)[0] for env, s in zip(plain, seeds, strict=True)])
    np.testing.assert_array_equal(obs, ref)
    if perturb is not None:
        for j in range(n):
            perturb(j, stepped[j].unwrapped)
            perturb(j, plain[j].unwrapped)
    active, terminated = np.ones(n, bool), 0
    succeeded = np.zeros(n, bool)
    current = ref.copy()
    while active.any():
        actions = np.stack([act(j, current[j]) for j in range(n)]).astype(np.float32)
        idx = np.flatnonzero(active)
        o, r, term, trunc, infos = batch.step(actions, active)
        for k, j in enumerate(idx):
            o_ref, r_ref, term_ref, trunc_ref, info = plain[j].step(actions[j])
            succeeded[j] |= bool(info.get("success", False))
            assert list(infos) == list(info) == ["success"]
            assert infos["success"].dtype == bool
            assert bool(infos["success"][k]) == bool(info["success"]), (task_name, j)
            np.testing.assert_array_equal(o[k], o_ref)
            assert r[k] == r_ref, (task_name, j, r[k], r_ref)
            assert (bool(term[k]), bool(trunc[k])) == (term_ref, trunc_ref)
            current[j] = o_ref
            if term_ref or trunc_ref:
                active[j] = False
                terminated += int(term_ref)
    batch.close()
    if successes is not None:
        successes.extend(succeeded.tolist())
    return terminated


@pytest.mark.parametrize("task_name", TASKS)
@pytest.mark.parametrize("threads", [1, 2])
def test_batch_matches_env_step_with_random_actions(task_name, threads):
    rng = np.random.default_rng(0)
    dim = get_task(task_name).make_env().action_space.shape[0]
    terminated = _compare(
        task_name, lambda j, obs: rng.uniform(-1.3, 1.3, dim), n=4, threads=threads
    )
    if task_name == "pen":
        assert terminated > 0  # random actions drop the pen: PenDropTermination's branch


def test_batch_matches_env_step_with_the_door_open():
    """The door's bonus branches (hinge beyond 0.2, 1.0 and 1.35 rad), set by hand."""
    rng = np.random.default_rng(1)

    def open_door(j, base):
        qpos, qvel = base.data.qpos.copy(), base.data.qvel.copy()
        qpos[base.door_hinge_addrs] = (0.5, 1.2, 1.5)[j]
        base.set_state(qpos, qvel)

    _compare("door", lambda j, obs: rng.uniform(-0.2, 0.2, 28), perturb=open_door)


@pytest.mark.skipif(not EXPERTS.is_dir(), reason="the Adroit experts are not beside the project")
@pytest.mark.parametrize("task_name", TASKS)
def test_batch_matches_env_step_with_the_expert(task_name):
    """The experts reach the success branches (lifted objects, goals)."""
    expert = load_expert(str(EXPERTS / f"{task_name}.npz"))
    successes: list[bool] = []
    _compare(task_name, lambda j, obs: expert.mean_action(obs), n=2, successes=successes)
    assert successes == [True, True]  # the success branches were stepped, batch and env alike


def test_batch_kind_refuses_other_envs():
    assert batch_kind(gym.make("Hopper-v5")) is None
    door = get_task("door").make_env()
    assert batch_kind(door) == "door" and batch_kind(get_task("pen").make_env()) == "pen"
    assert batch_kind(gym.wrappers.ClipAction(door)) is None  # a wrapper could change the step
    with pytest.raises(ValueError, match="one Adroit task"):
        AdroitBatch([door, get_task("pen").make_env()])
    assert batched([door, get_task("pen").make_env()]) is None  # the factory: tasks mixed
    assert batched([gym.wrappers.ClipAction(door)]) is None
    assert isinstance(batched([door], threads=1), AdroitBatch)


@pytest.mark.parametrize("task_name", ["door", "pen"])
def test_evaluator_batched_equals_env_step(task_name):
    env = get_task(task_name).make_env()
    spec = PolicySpec(env.observation_space.shape[0], env.action_space.shape[0], hidden=(16,))
    params = jax.vmap(lambda k: init_policy(k, spec))(jax.random.split(jax.random.PRNGKey(2), 2))
    fast = Evaluator(get_task(task_name), spec, members=2, episodes=2)
    slow = Evaluator(get_task(task_name), spec, members=2, episodes=2, batched=False)
    assert isinstance(fast._batch, AdroitBatch) and slow._batch is None
    a, b = fast(params), slow(params)
    np.testing.assert_array_equal(a.lengths, b.lengths)
    np.testing.assert_array_equal(a.returns, b.returns)
    fast.close()
    slow.close()


def test_pen_200_runs_its_200_steps_where_pen_ends_when_the_pen_drops():
    """``pen-200`` is AdroitHandPen-v1 as gymnasium-robotics registers it: the same random
    actions drop the pen and end ``pen``'s episodes, and run ``pen-200``'s to 200 steps (the
    batch still equal to ``env.step``); no D4RL reference scores for it."""
    from poil.envs.tasks import time_limit

    first = np.random.default_rng(0)
    assert _compare("pen", lambda j, obs: first.uniform(-1.3, 1.3, 24), n=2) > 0
    again = np.random.default_rng(0)
    assert _compare("pen-200", lambda j, obs: again.uniform(-1.3, 1.3, 24), n=2) == 0
    assert time_limit(get_task("pen-200").make_env()) == 200
    assert get_task("pen-200").normalized_score(1000.0) is None
