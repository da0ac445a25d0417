"""Task registry: a task name maps to a pinned environment, its episode semantics and the
reference scores used to normalise returns.

Normalised score = 100 * (R - ref_min) / (ref_max - ref_min), with the D4RL constants
(``d4rl/infos.py`` and ``d4rl/hand_manipulation_suite/__init__.py``). Every score poil reports
carries ``ref_source`` so that a reader knows which reference it used.

On the command line a task's own gymnasium id (``Hopper-v5``, ``AdroitHandPen-v1``) means that
task (:func:`resolve_task`); ``--raw-env`` keeps it, as any other registered gymnasium id (e.g.
``Ant-v5``), as a task of its own: gymnasium's episode length and ending, no reference scores
(its normalised score is ``None``).
"""

from __future__ import annotations

import contextlib
import io
import warnings
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

D4RL_SOURCE = "D4RL reference scores (d4rl/infos.py, d4rl/hand_manipulation_suite/__init__.py)"
PEN_DROP_HEIGHT = 0.075  # D4RL pen-v0: the episode ends when the pen's z falls below this


class MujocoWarning(UserWarning):
    """A warning MuJoCo's compiler gave while a model loaded."""


_MUJOCO_WARNED: set[str] = set()


@contextlib.contextmanager
def mujoco_warnings_once():
    """MuJoCo prints its compiler's warnings each time a model loads (mujoco 4 deprecates the
    ``settotalmass`` of gymnasium's half_cheetah.xml), so an evaluation of 30 environments
    printed 30 copies. Within this block each message is a Python warning
    (:class:`MujocoWarning`) the first time in a process, and nothing after; a handler the
    user installed is left as it is."""
    import mujoco

    if mujoco.get_mju_user_warning() is not None:
        yield
        return

    def once(message: str) -> None:
        if message not in _MUJOCO_WARNED:
            _MUJOCO_WARNED.add(message)
            warnings.warn(message, MujocoWarning, stacklevel=2)

    mujoco.set_mju_user_warning(once)
    try:
        yield
    finally:
        mujoco.set_mju_user_warning(None)


class UnknownTaskError(ValueError):
    """Raised for a task name that is neither registered here nor a gymnasium id."""


@dataclass(frozen=True)
class Task:
    """A benchmark task: which environment, how long an episode lasts, how scores normalise."""

    name: str
    env_id: str
    max_episode_steps: int
    ref_min: float | None = None
    ref_max: float | None = None
    ref_source: str | None = None
    terminate_on_pen_drop: bool = False
    suite: str = "gymnasium"

    def make_env(self, **kwargs: Any) -> gym.Env:
        """A fresh environment with this task's episode semantics."""
        _register_robotics()
        with mujoco_warnings_once():
            env = gym.make(self.env_id, max_episode_steps=self.max_episode_steps, **kwargs)
        if self.terminate_on_pen_drop:
            env = PenDropTermination(env)
        return env

    @property
    def protocol(self) -> str:
        """How an episode runs and scores, in words: "100 steps, ends when the pen drops, D4RL
        reference scores"."""
        parts = [f"{self.max_episode_steps} steps"]
        if self.terminate_on_pen_drop:
            parts.append("ends when the pen drops")
        if self.ref_source is None:
            parts.append("no reference scores")
        else:
            parts.append(
                "D4RL reference scores" if self.ref_source == D4RL_SOURCE else self.ref_source
            )
        return ", ".join(parts)

    @property
    def reference_scores(self) -> dict[str, Any]:
        """What every record says of the normalisation: ``min``, ``max`` and ``source``."""
        return {"min": self.ref_min, "max": self.ref_max, "source": self.ref_source}

    def normalized_score(self, ret: float | np.ndarray) -> float | np.ndarray | None:
        """100 * (R - min) / (max - min), or None when the task has no reference scores."""
        if self.ref_min is None or self.ref_max is None:
            return None
        return (
            100.0
            * (np.asarray(ret, dtype=np.float64) - self.ref_min)
            / (self.ref_max - self.ref_min)
        )


def wrapper_chain(env: gym.Env) -> tuple[list[gym.Wrapper], gym.Env]:
    """The wrappers around ``env``, outermost first, and the environment inside them."""
    wrappers = []
    while isinstance(env, gym.Wrapper):
        wrappers.append(env)
        env = env.env
    return wrappers, env


def time_limit(env: gym.Env) -> int | None:
    """The ``max_episode_steps`` of ``env``'s TimeLimit wrapper, None without one."""
    limits = [w for w in wrapper_chain(env)[0] if isinstance(w, gym.wrappers.TimeLimit)]
    return int(limits[0]._max_episode_steps) if limits else None


class PenDropTermination(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Ends a pen episode when the pen drops, as D4RL's ``pen-v0`` did.

    gymnasium-robotics' ``AdroitHandPen-v1`` never terminates (its drop check is commented out).
    Recording the constructor arguments puts the wrapper in the env spec, so a Minari dataset's
    ``recover_environment()`` rebuilds the same semantics.
    """

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)

    def step(self, action):  # noqa: D102
        obs, reward, terminated, truncated, info = self.env.step(action)
        base = self.env.unwrapped
        obj_z = float(base.data.xpos[base.obj_body_id][2])
        if obj_z < PEN_DROP_HEIGHT:
            terminated = True
        return obs, reward, terminated, truncated, info


def _mujoco(name: str, env_id: str, ref_min: float, ref_max: float) -> Task:
    return Task(name, env_id, 1000, ref_min, ref_max, D4RL_SOURCE, suite="mujoco")


def _adroit(name: str, env_id: str, steps: int, ref_min: float, ref_max: float, **kw) -> Task:
    return Task(name, env_id, steps, ref_min, ref_max, D4RL_SOURCE, suite="adroit", **kw)


TASKS: dict[str, Task] = {
    t.name: t
    for t in (
        _mujoco("halfcheetah", "HalfCheetah-v5", -280.178953, 12135.0),
        _mujoco("hopper", "Hopper-v5", -20.272305, 3234.3),
        _mujoco("walker2d", "Walker2d-v5", 1.629008, 4592.3),
        # The v4 model files (v5 changed, among others, Walker2d's left-foot friction): the
        # readings study's H4, with the same D4RL reference scores.
        _mujoco("halfcheetah-v4", "HalfCheetah-v4", -280.178953, 12135.0),
        _mujoco("hopper-v4", "Hopper-v4", -20.272305, 3234.3),
        _mujoco("walker2d-v4", "Walker2d-v4", 1.629008, 4592.3),
        _adroit("door", "AdroitHandDoor-v1", 200, -56.512833, 2880.5693087298737),
        _adroit("hammer", "AdroitHandHammer-v1", 200, -274.856578, 12794.134825156867),
        _adroit(
            "pen",
            "AdroitHandPen-v1",
            100,
            96.262799,
            3076.8331017826877,
            terminate_on_pen_drop=True,
        ),
        _adroit("relocate", "AdroitHandRelocate-v1", 200, -6.425911, 4233.877797728884),
        # Pen as gymnasium-robotics registers it (200 steps, no end when the pen drops), for
        # evaluating pen policies under the other episode semantics a reproduction may have
        # used; D4RL's reference scores are for 100-step episodes, so it has none.
        Task("pen-200", "AdroitHandPen-v1", 200, suite="adroit"),
    )
}


def _register_robotics() -> None:
    # gymnasium-robotics prints a notice at import that the v1 dense rewards of door, hammer and
    # relocate changed in 1.2.1 (its PR #220). The README documents the difference once; the
    # notice would otherwise interleave with every command's output.
    with warnings.catch_warnings(), contextlib.redirect_stderr(io.StringIO()):
        warnings.simplefilter("ignore")
        import gymnasium_robotics

    gym.register_envs(gymnasium_robotics)


def register_task_envs() -> None:
    """Make every task's environment id known to ``gym.make``: gymnasium registers the MuJoCo
    ones itself, gymnasium-robotics the Adroit ones when it is first imported."""
    if any(t.env_id not in gym.registry for t in TASKS.values()):
        _register_robotics()


def get_task(name: str) -> Task:
    """The registered task ``name``, or a reference-free task for any gymnasium id (as
    gymnasium registers it: see :func:`resolve_task` for what the command line does)."""
    if name in TASKS:
        return TASKS[name]
    _register_robotics()
    if name in gym.registry:
        spec = gym.registry[name]
        return Task(name, name, int(spec.max_episode_steps or 1000))
    raise UnknownTaskError(
        f"unknown task {name!r}: expected one of {sorted(TASKS)} or a registered gymnasium id"
    )


def resolve_task(name: str, raw: bool = False) -> tuple[Task, str | None]:
    """The task a ``--task`` value names, and a note to print when it is a task's gymnasium id.

    A task's own gymnasium id is that task (the first registered with it: ``AdroitHandPen-v1``
    is ``pen``, not ``pen-200``), so that it trains, evaluates and scores under the task's
    protocol rather than gymnasium's plain one. ``raw`` (``--raw-env``) keeps the id as a task
    of its own; it is for gymnasium ids only.
    """
    if name in TASKS:
        if raw:
            raise UnknownTaskError(
                f"--raw-env: {name!r} is a poil task, not a gymnasium id (its environment as "
                f"gymnasium registers it: --task {TASKS[name].env_id} --raw-env)"
            )
        return TASKS[name], None
    plain = get_task(name)
    task = None if raw else next((t for t in TASKS.values() if t.env_id == name), None)
    if task is None:
        return plain, None
    note = (
        f"{name} is task {task.name!r} ({task.protocol}): using it; --raw-env keeps "
        f"gymnasium's {name} ({plain.protocol})"
    )
    return task, note


def env_spaces(task: Task) -> tuple[int, int, np.ndarray, np.ndarray]:
    """(obs_dim, act_dim, action_low, action_high) of the task's environment."""
    env = task.make_env()
    try:
        obs_space, act_space = env.observation_space, env.action_space
        if not isinstance(act_space, gym.spaces.Box) or len(act_space.shape) != 1:
            raise ValueError(f"task {task.name}: expected a 1-D Box action space, got {act_space}")
        return (
            int(np.prod(obs_space.shape)),
            int(act_space.shape[0]),
            act_space.low.astype(np.float32),
            act_space.high.astype(np.float32),
        )
    finally:
        env.close()
