"""A trained policy as a product: load it, act with it, export it (``poil-policy/1``).

``poil train`` keeps every member's latest policy beside its checkpoint, and each member's
best-evaluated one (``poil.training.run_dir.POLICY_FILES``), so a run directory needs no dataset
to be evaluated, loaded or exported. :func:`load_policy` reads a run directory or an exported
file, ``poil expert export``'s (a TD3 or SAC actor) among them; ``Policy.act`` takes numpy
observations and returns numpy actions inside the action bounds (state normalisation, head and
bounds are inside the policy).

The file format is :mod:`poil.data.policy_file`; ``poil collect --expert`` reads it with
:func:`poil.data.policy_file.as_expert` (numpy, no JAX).
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from poil.data.dataset import DataError
from poil.data.policy_file import EXPERT_TRAINER, read_policies, save_policies, trained_by
from poil.training.run_dir import RunDir

if TYPE_CHECKING:
    from poil.nets.policy import PolicySpec


@dataclass(frozen=True)
class ActorConfig:
    """The config of a policy that no registered algorithm owns: an expert run's actor (TD3 or
    SAC, ``poil expert train``), which acts with :func:`poil.nets.policy.act` on ``policy``."""

    policy: PolicySpec


@dataclass
class Policy:
    """One member's policy. ``act(obs)`` maps raw observations (``(obs_dim,)`` or
    ``(N, obs_dim)``) to environment actions within the bounds."""

    algo: str
    task: str
    env_id: str
    obs_dim: int
    act_dim: int
    member: dict[str, Any]
    """The member's seed and hyper-parameters."""
    params: Any
    config: Any
    """The algorithm's config (policy shape and options) the run used; an :class:`ActorConfig`
    for an expert run's actor."""
    provenance: dict[str, Any] = field(default_factory=dict)
    source: str = ""
    which: str = "last"
    step: int | None = None
    setting: str = ""
    """What sets its run apart beyond the hyper-parameters (``--head tanh --tanh-eps 0.001``)."""

    def __post_init__(self) -> None:
        import jax

        algo, cfg = self.algo, self.config

        def step(params, obs, key, deterministic):
            return _act_fn(algo, cfg, deterministic)(params, obs, key)

        self._act = jax.jit(step, static_argnums=3)
        self._key = jax.random.PRNGKey(0)

    def act(
        self, obs: np.ndarray, deterministic: bool = True, seed: int | None = None
    ) -> np.ndarray:
        """Actions for ``obs``. Stochastic actions draw from ``seed``'s key when given, else
        from the policy's own key, split at every call (fresh, reproducible noise)."""
        import jax

        x = np.asarray(obs, dtype=np.float32)
        single = x.ndim == 1
        x = np.atleast_2d(x)
        if x.ndim != 2 or x.shape[1] != self.obs_dim:
            raise ValueError(
                f"{self.source}: observation: expected shape ({self.obs_dim},) or "
                f"(N, {self.obs_dim}), got {np.shape(obs)}"
            )
        if seed is not None:
            key = jax.random.PRNGKey(seed)
        else:
            self._key, key = jax.random.split(self._key)
        out = np.asarray(self._act(self.params, x, key, deterministic))
        return out[0] if single else out

    def __repr__(self) -> str:
        from poil.training.config import hparams_label

        return (
            f"Policy({self.algo} on {self.task}"
            + (f", {self.setting}" if self.setting else "")
            + f", member seed {self.member['seed']}"
            + (f" ({hparams_label(self.algo, hp)})" if (hp := self.member.get("hparams")) else "")
            + f", {self.which} from {self.source})"
        )


def _algo_config(meta: dict[str, Any], source: str | Path) -> Any:
    """The config that rebuilds the file's policy: its algorithm's, or an expert actor's."""
    from poil.algos import get_algorithm
    from poil.training.config import TrainConfig
    from poil.training.run import make_algo_config, policy_spec

    if trained_by(meta) == EXPERT_TRAINER:
        from poil.nets.policy import PolicySpec

        record = {k: tuple(v) if isinstance(v, list) else v for k, v in meta["policy"].items()}
        try:
            spec = PolicySpec(**record)
        except (TypeError, ValueError) as e:
            raise DataError(f"{source}: field 'meta.policy': expected a PolicySpec: {e}") from e
        if (spec.obs_dim, spec.act_dim) != (int(meta["obs_dim"]), int(meta["act_dim"])):
            raise DataError(
                f"{source}: field 'meta.policy': expected obs_dim {meta['obs_dim']} / act_dim "
                f"{meta['act_dim']} (the file's), got {spec.obs_dim} / {spec.act_dim}"
            )
        return ActorConfig(spec)
    cfg = TrainConfig.from_json(meta["config"])
    algo = get_algorithm(meta["algo"])
    spec = policy_spec(cfg, int(meta["obs_dim"]), int(meta["act_dim"]))
    return make_algo_config(algo, cfg, spec)


def _act_fn(algo: str, config: Any, deterministic: bool) -> Any:
    """``(params, obs, key) -> environment action`` of one member."""
    if isinstance(config, ActorConfig):
        from functools import partial

        from poil.nets.policy import act

        return partial(act, config.policy, deterministic=deterministic)
    from poil.algos import get_algorithm

    return get_algorithm(algo).act_fn(config, deterministic)


def _run_settings(meta: dict[str, Any], source: str | Path) -> tuple[int, str]:
    """(the run's evaluation seed, what sets it apart as flags: ``setting_flags``) of a file;
    an expert run's are its ``ExpertConfig``'s seed and no flags."""
    from poil.training.config import TrainConfig, setting_flags

    if trained_by(meta) == EXPERT_TRAINER:
        seed = meta["config"].get("eval_seed")
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise DataError(
                f"{source}: field 'meta.config.eval_seed': expected an integer, got {seed!r}"
            )
        return seed, ""
    cfg = TrainConfig.from_json(meta["config"])
    return cfg.eval_seed, setting_flags(cfg)


def choose_member(
    members: list[dict[str, Any]],
    member: int | None = None,
    seed: int | None = None,
    hparams: dict[str, float] | None = None,
    source: str = "",
) -> int:
    """The index of the member asked for: by index, or by seed and hyper-parameters; with no
    choice member 0 (a warning names it when there are several)."""
    if member is not None:
        if not 0 <= member < len(members):
            raise ValueError(f"{source}: member {member}: expected 0 .. {len(members) - 1}")
        return member
    if seed is None and hparams is None:
        if len(members) > 1:
            warnings.warn(
                f"{source}: {len(members)} members; using member 0 ({members[0]}); choose "
                "one with --member or --seed (member=, seed= or hparams= from Python)",
                stacklevel=3,
            )
        return 0
    found = [
        i
        for i, m in enumerate(members)
        if (seed is None or m["seed"] == seed)
        and (hparams is None or all(m["hparams"].get(k) == v for k, v in hparams.items()))
    ]
    if len(found) != 1:
        raise ValueError(
            f"{source}: seed={seed} hparams={hparams}: expected one member, matched "
            f"{len(found)} of {members}"
        )
    return found[0]


def _policy_file(path: Path, which: str) -> Path:
    run = RunDir(path)
    file = run.policies_path(which)  # the check of ``which`` for a file too
    if not path.exists():
        raise DataError(f"{path}: no such run directory or policy file")
    if path.is_dir():
        run.required_record()
        if not file.is_file():
            raise DataError(
                f"{path}: no {file.name}: a run trained before poil kept its policies "
                "(evaluate it with `poil eval --run`, which rebuilds it from its dataset)"
            )
        return file
    return path


def _member_of(
    path: str | Path, member: int | None, seed: int | None, hparams: dict | None, which: str
) -> tuple[dict[str, Any], dict[str, Any], int]:
    """(stacked params, meta, the chosen member's index) of a run directory or a file."""
    params, meta = read_policies(_policy_file(Path(path), which))
    return params, meta, choose_member(meta["members"], member, seed, hparams, str(path))


def load_policy(
    path: str | Path,
    member: int | None = None,
    *,
    seed: int | None = None,
    hparams: dict[str, float] | None = None,
    which: str = "last",
) -> Policy:
    """The policy of a ``poil train`` run directory (its ``which`` = "last" or "best" policy
    of one member) or of an exported ``poil-policy/1`` file. Every task's environment id is
    then known to ``gym.make``, ``policy.env_id`` among them (the Adroit ones are registered
    by gymnasium-robotics, which a plain ``import gymnasium`` does not import)."""
    import jax

    from poil.envs.tasks import register_task_envs

    register_task_envs()
    params, meta, i = _member_of(path, member, seed, hparams, which)
    one = jax.tree.map(lambda x: x[i], params)
    steps = meta.get("steps") or [None] * len(meta["members"])
    return Policy(
        algo=meta["algo"],
        task=meta["task"],
        env_id=meta.get("env_id", meta["task"]),
        obs_dim=int(meta["obs_dim"]),
        act_dim=int(meta["act_dim"]),
        member=meta["members"][i],
        params=one,
        config=_algo_config(meta, path),
        provenance=meta.get("provenance", {}),
        source=str(path),
        which=meta.get("which", which),
        step=steps[i],
        setting=_run_settings(meta, path)[1],
    )


def export_policy(
    run: str | Path,
    out: str | Path,
    member: int | None = None,
    *,
    seed: int | None = None,
    hparams: dict[str, float] | None = None,
    which: str = "last",
) -> Path:
    """One member of a run directory as a self-contained ``poil-policy/1`` file."""
    import jax

    params, meta, i = _member_of(run, member, seed, hparams, which)
    one = jax.tree.map(lambda x: x[i : i + 1], params)
    steps = meta.get("steps") or [None] * len(meta["members"])
    meta = {**meta, "members": [meta["members"][i]], "steps": [steps[i]], "exported_from": str(run)}
    save_policies(out, one, meta)
    return Path(out)


def evaluate_policies(
    path: str | Path,
    episodes: int = 10,
    eval_seed: int | None = None,
    *,
    which: str = "last",
    task: str | None = None,
    deterministic: bool = True,
) -> dict[str, Any]:
    """Roll out every member of a run directory's (or an exported file's) policies, with no
    dataset: per member the mean and std of the return, the normalised score and the length.
    ``task`` overrides the file's (an environment with the same spaces)."""
    import jax

    from poil.envs.tasks import env_spaces, get_task
    from poil.evaluate.rollout import Evaluator

    file = _policy_file(Path(path), which)
    params, meta = read_policies(file)
    the_task = get_task(task or meta["task"])
    obs_dim, act_dim, _, _ = env_spaces(the_task)
    if (obs_dim, act_dim) != (int(meta["obs_dim"]), int(meta["act_dim"])):
        raise DataError(
            f"{path}: the policy takes obs_dim {meta['obs_dim']} / act_dim {meta['act_dim']}; "
            f"task {the_task.name} ({the_task.env_id}) has {obs_dim} / {act_dim}"
        )
    cfg = _algo_config(meta, path)
    one = _act_fn(meta["algo"], cfg, deterministic)
    run_seed, setting = _run_settings(meta, path)

    members = meta["members"]
    seed = run_seed if eval_seed is None else eval_seed
    evaluator = Evaluator(
        the_task, cfg.policy, len(members), episodes, seed, deterministic=deterministic, policy=one
    )
    try:
        result = evaluator(jax.tree.map(np.asarray, params))
    finally:
        evaluator.close()
    steps = meta.get("steps") or [None] * len(members)
    return {
        "policies": str(file),
        "step": steps[0] if len(set(steps)) == 1 else None,
        "which": meta.get("which", which),
        "algo": meta["algo"],
        "task": the_task.name,
        "env_id": the_task.env_id,
        "episodes": episodes,
        "eval_seed": seed,
        "deterministic": deterministic,
        "setting": setting,
        "members": [
            {**m, "step": steps[i], **member_result(the_task, result, i)}
            for i, m in enumerate(members)
        ],
        "reference_scores": the_task.reference_scores,
    }


def member_result(task: Any, result: Any, i: int) -> dict[str, Any]:
    """Member ``i``'s line of an evaluation: mean and std of the return, its normalised score
    (None without reference scores) and the mean episode length."""
    score = task.normalized_score(float(result.returns[i].mean()))
    return {
        "return_mean": float(result.returns[i].mean()),
        "return_std": float(result.returns[i].std()),
        "score": None if score is None else float(score),
        "length_mean": float(np.mean(result.lengths[i])),
    }


def format_evaluation(out: dict[str, Any]) -> str:
    """The evaluation as the table ``poil train`` prints: one row per hyper-parameter setting,
    mean ± std over its seeds of each seed's mean return (and score); a setting of one member
    (an exported policy) shows the spread over its episodes instead, and says so."""
    from poil.training.config import hparams_label

    source = (out.get("reference_scores") or {}).get("source")
    setting = out.get("setting")
    groups: dict[str, list[dict[str, Any]]] = {}
    for m in out["members"]:
        groups.setdefault(json.dumps(m["hparams"], sort_keys=True), []).append(m)
    over_episodes = all(len(ms) == 1 for ms in groups.values())
    n = out["episodes"]
    spread = f"std over {n} episode{'s' * (n != 1)}" if over_episodes else "std over seeds"
    lines = [
        f"{out['algo']} on {out['task']} ({out['env_id']})"
        + (f", {setting}" if setting else "")
        + f", {out['which']} policies, {out['episodes']} episode(s) per member from seed "
        f"{out['eval_seed']}"
        + ("" if out["deterministic"] else ", sampled actions")
        + (f"; scores normalised with {source}" if source else "; no reference scores"),
        "",
        f"| hparams | seeds | return (± {spread}) | score | length |",
        "|---|---|---|---|---|",
    ]

    def cell(values: list[Any]) -> str:
        values = [v for v in values if v is not None]
        return f"{np.mean(values):.1f} ± {np.std(values):.1f}" if values else "n/a"

    for key, ms in groups.items():
        hp = hparams_label(out["algo"], json.loads(key))
        if over_episodes:
            (m,) = ms
            ret = f"{m['return_mean']:.1f} ± {m['return_std']:.1f}"
            score = "n/a" if m["score"] is None else f"{m['score']:.1f}"
            length = f"{m['length_mean']:.1f}"
        else:
            ret, score = cell([m["return_mean"] for m in ms]), cell([m["score"] for m in ms])
            length = cell([m["length_mean"] for m in ms])
        lines.append(f"| {hp} | {len(ms)} | {ret} | {score} | {length} |")
    return "\n".join(lines)
