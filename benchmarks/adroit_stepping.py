"""Adroit: how much of ``env.step`` is Python around the physics, and what batched evaluation
gains from stepping the environments together (``poil.envs.adroit``).

    python benchmarks/adroit_stepping.py            # pin with taskset -c 1 for one core

Prints, per task, ``env.step`` against the physics calls alone (zero actions, 1000 steps), and
the evaluator (3 members x 10 episodes, a 256-256 policy, best of two) batched against
``batched=False``.
"""

from __future__ import annotations

import time

import jax
import mujoco
import numpy as np

from poil.envs.tasks import get_task
from poil.evaluate.rollout import Evaluator
from poil.nets.policy import PolicySpec, init_policy


def python_share(name: str, steps: int = 1000) -> tuple[float, float]:
    """Microseconds per ``env.step`` and per physics call alone (the calls gymnasium makes)."""
    env = get_task(name).make_env()
    base = env.unwrapped
    action = np.zeros(env.action_space.shape, np.float32)
    env.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(action)
    full = (time.perf_counter() - t0) / steps
    env.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(steps):
        base.data.ctrl[:] = base.act_mean
        mujoco.mj_step(base.model, base.data, nstep=base.frame_skip)
        mujoco.mj_rnePostConstraint(base.model, base.data)
    return full * 1e6, (time.perf_counter() - t0) / steps * 1e6


def evaluation_rates(name: str) -> tuple[float, float]:
    """Environment steps/s of the evaluator, batched and through ``env.step`` (best of two)."""
    env = get_task(name).make_env()
    spec = PolicySpec(env.observation_space.shape[0], env.action_space.shape[0], hidden=(256, 256))
    params = jax.vmap(lambda k: init_policy(k, spec))(jax.random.split(jax.random.PRNGKey(0), 3))
    best = {}
    for batched in (True, False, True, False):
        evaluator = Evaluator(get_task(name), spec, members=3, episodes=10, batched=batched)
        evaluator(params)  # compilation apart
        t0 = time.perf_counter()
        result = evaluator(params)
        rate = int(result.lengths.sum()) / (time.perf_counter() - t0)
        best[batched] = max(best.get(batched, 0.0), rate)
        evaluator.close()
    return best[True], best[False]


def main() -> None:
    for name in ("door", "hammer", "pen", "relocate"):
        full, physics = python_share(name)
        batched, plain = evaluation_rates(name)
        print(
            f"{name}: env.step {full:.0f} us, physics {physics:.0f} us "
            f"(python {100 * (full - physics) / full:.1f}%); evaluation {batched:.0f} against "
            f"{plain:.0f} steps/s ({batched / plain:.2f} x)"
        )


if __name__ == "__main__":
    main()
