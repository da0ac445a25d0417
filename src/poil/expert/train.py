"""``poil expert train``: an online RL expert (TD3 or SAC) for any task, resumable, with a curve.

The host steps one environment; transitions are staged and, every ``update_every`` steps, one
jitted call inserts them into the on-device replay buffer and runs ``update_every`` updates
in a ``lax.scan`` (SpinningUp's schedule: the actor acting in the environment lags by at most
that many updates). Randomness: warm-up actions step t come from ``default_rng([seed, t])``,
policy noise from ``fold_in(key, t)``, batches from the state's key; episode k resets with
``seed * 1_000_003 + k``. A resumed run restarts its current episode (the simulator state is not
checkpointed); everything else continues exactly. The actor of the best evaluation so far is
kept as ``best_actor.npz`` (``poil-policy/1``, :mod:`poil.expert.export`), since returns of an
RL run fluctuate between evaluations; ``poil expert export --which best|last`` picks one.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from types import ModuleType
from typing import Any, Literal

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from poil import plotting
from poil.envs.tasks import env_spaces, get_task
from poil.evaluate.rollout import Evaluator
from poil.expert import sac, td3
from poil.expert.config import ExpertConfig
from poil.nets.policy import PolicySpec
from poil.provenance import provenance
from poil.training.checkpoint import load_checkpoint
from poil.training.loop import stack
from poil.training.run_dir import RunDir
from poil.types import DataStats

ALGOS: dict[str, ModuleType] = {"td3": td3, "sac": sac}
BEST_ACTOR = "best_actor.npz"
"""The actor of the run's best evaluation so far (``poil-policy/1``; ``poil-actor/1`` in runs
trained before)."""


def _made_by(run: RunDir) -> dict[str, Any]:
    """The provenance of the run's last start, from its record."""
    return {k: v for k, v in (run.record() or {}).items() if k not in ("config", "env_id")}


@struct.dataclass
class Buffer:
    observations: jnp.ndarray
    actions: jnp.ndarray
    rewards: jnp.ndarray
    next_observations: jnp.ndarray
    terminations: jnp.ndarray
    size: jnp.ndarray


def _empty_buffer(capacity: int, obs_dim: int, act_dim: int) -> Buffer:
    z = jnp.zeros
    return Buffer(
        z((capacity, obs_dim)),
        z((capacity, act_dim)),
        z((capacity,)),
        z((capacity, obs_dim)),
        z((capacity,)),
        jnp.zeros((), jnp.int32),
    )


def _make_block(algo: ModuleType, acfg: Any, hp: Any, batch_size: int, updates: int):
    """Insert a block of transitions at the buffer's end, then run ``updates`` updates."""

    def block(state: Any, buf: Buffer, staged: dict[str, jnp.ndarray]):
        k = staged["rewards"].shape[0]
        start = buf.size % buf.rewards.shape[0]
        fields = {}
        for name in ("observations", "actions", "rewards", "next_observations", "terminations"):
            fields[name] = jax.lax.dynamic_update_slice_in_dim(
                getattr(buf, name), staged[name], start, axis=0
            )
        buf = Buffer(**fields, size=buf.size + k)  # total inserted; the ring wraps by modulo
        filled = jnp.minimum(buf.size, buf.rewards.shape[0])

        def step(state, _):
            key, sub = jax.random.split(state.key)
            idx = jax.random.randint(sub, (batch_size,), 0, filled)
            batch = {n: getattr(buf, n)[idx] for n in fields}
            state, metrics = algo.update(acfg, state.replace(key=key), batch, hp)
            return state, metrics

        if updates == 0:
            return state, buf, {}
        state, metrics = jax.lax.scan(step, state, None, length=updates)
        return state, buf, jax.tree.map(jnp.nanmean, metrics)  # td3 skips some actor steps

    return jax.jit(block, donate_argnums=(0, 1))


def _curve_png(path: Path, rows: list[dict[str, Any]], title: str) -> None:
    fig, ax = plotting.pyplot().subplots(figsize=(6, 3.5))
    steps = [r["step"] for r in rows]
    plotting.band(ax, steps, [r["return_mean"] for r in rows], [r["return_std"] for r in rows])
    ax.set(xlabel="environment steps", ylabel="deterministic return", title=title)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    plotting.save(fig, path, dpi=110)


def _setup(cfg: ExpertConfig):
    """(task, policy spec, algorithm module, its config, its hparams, data stats)."""
    if cfg.algo not in ALGOS:
        raise ValueError(f"expert algo: expected one of {sorted(ALGOS)}, got {cfg.algo!r}")
    task = get_task(cfg.task)
    obs_dim, act_dim, low, high = env_spaces(task)
    spec = PolicySpec(obs_dim, act_dim, tuple(cfg.hidden), head="tanh")
    algo = ALGOS[cfg.algo]
    acfg = algo.Config(spec, tuple(cfg.hidden), cfg.gamma, cfg.tau)
    hp = algo.Hparams(*(cfg.lr for _ in dataclasses.fields(algo.Hparams)))
    stats = DataStats(jnp.zeros(obs_dim), jnp.ones(obs_dim), jnp.asarray(low), jnp.asarray(high))
    return task, spec, algo, acfg, hp, stats


def _write_evaluations(
    cfg: ExpertConfig,
    out: Path,
    task: Any,
    spec: Any,
    actor: Any,
    eval_rows: list[dict[str, Any]],
    metric_rows: list[dict[str, Any]],
) -> None:
    """After an evaluation: the best actor so far (``best_actor.npz``), the evaluations, the
    metrics and the learning curve."""
    from poil.expert.export import export_actor

    run = RunDir(out)
    if eval_rows[-1]["return_mean"] == max(r["return_mean"] for r in eval_rows):
        step = eval_rows[-1]["step"]
        export_actor(
            cfg, spec, actor, out / BEST_ACTOR, which="best", step=step, provenance=_made_by(run)
        )
    run.write_records(metric_rows, eval_rows)
    _curve_png(
        out / "curve.png", eval_rows, f"{cfg.algo.upper()} on {task.env_id}, seed {cfg.seed}"
    )


def train_expert(
    cfg: ExpertConfig, out: str | Path, *, resume: bool = False, progress: bool = True
):
    """Run TD3 or SAC; returns the evaluation rows. Writes into ``out`` a run directory
    (``poil.training.run_dir``: record, metrics, evaluations, checkpoint), ``curve.png`` and
    ``best_actor.npz``."""
    cfg.validate()
    run = RunDir(out, "an expert run")
    setup = _setup(cfg)
    record = run.record()
    same = (
        None
        if record is None
        else record["config"] == json.loads(json.dumps(dataclasses.asdict(cfg)))
    )
    run.check(same, resume)
    run.create()
    with run.locked():
        run.write_record(
            {"config": dataclasses.asdict(cfg), "env_id": setup[0].env_id, **provenance()}
        )
        return _train_expert(cfg, run, progress, setup)


def _start(cfg: ExpertConfig, run: RunDir, setup: tuple, root: jax.Array) -> tuple:
    """(state, replay buffer, step, episode, evaluations, metrics): fresh, or the checkpoint's."""
    _, spec, algo, acfg, hp, stats = setup
    state = algo.init(jax.random.fold_in(root, 0), acfg, hp, stats)
    buf = _empty_buffer(cfg.buffer_size, spec.obs_dim, spec.act_dim)
    if (restored := run.load((state, buf))) is None:
        return state, buf, 0, 0, [], []
    (state, buf), meta = restored
    state, buf = jax.tree.map(jnp.asarray, (state, buf))
    return state, buf, meta["step"], meta["episode"], meta["eval"], meta["metrics"]


def _train_expert(
    cfg: ExpertConfig, run: RunDir, progress: bool, setup: tuple
) -> list[dict[str, Any]]:
    """``train_expert`` once the run directory is this process's (locked): ``setup`` is
    :func:`_setup`'s (task, policy spec, algorithm, its config and hyper-parameters, stats)."""
    from tqdm.auto import tqdm

    task, spec, algo, acfg, hp, stats = setup
    out = run.path
    low, high = np.asarray(stats.action_low), np.asarray(stats.action_high)
    root = jax.random.PRNGKey(cfg.seed)
    state, buf, step, episode, eval_rows, metric_rows = _start(cfg, run, setup, root)
    act_key = jax.random.fold_in(root, 1)
    explore = jax.jit(lambda p, o, k: algo.explore(acfg, p, o, k))
    insert_only = _make_block(algo, acfg, hp, cfg.batch_size, 0)
    train_block = _make_block(algo, acfg, hp, cfg.batch_size, cfg.update_every)
    evaluator = Evaluator(task, spec, 1, cfg.eval_episodes, cfg.eval_seed)
    env = task.make_env()
    obs, _ = env.reset(seed=cfg.seed * 1_000_003 + episode)
    staged: dict[str, list] = {
        k: [] for k in ("observations", "actions", "rewards", "next_observations", "terminations")
    }
    episode_return, recent = 0.0, []
    bar = tqdm(total=cfg.steps, initial=step, disable=not progress, unit="step", dynamic_ncols=True)
    t_block = time.perf_counter()
    try:
        while step < cfg.steps:
            if step < cfg.start_steps:
                action = np.random.default_rng([cfg.seed, step]).uniform(low, high)
            else:
                key = jax.random.fold_in(act_key, step)
                action = np.asarray(explore(state.actor, obs.astype(np.float32), key))
            nxt, reward, terminated, truncated, _ = env.step(action)
            normalised = 2.0 * (action - low) / (high - low) - 1.0
            for name, value in zip(
                staged, (obs, normalised, reward, nxt, float(terminated)), strict=True
            ):
                staged[name].append(value)
            episode_return += float(reward)
            obs = nxt
            step += 1
            if terminated or truncated:
                recent = (recent + [episode_return])[-10:]
                episode_return, episode = 0.0, episode + 1
                obs, _ = env.reset(seed=cfg.seed * 1_000_003 + episode)
            if step % cfg.update_every == 0:
                block = {k: jnp.asarray(np.asarray(v, np.float32)) for k, v in staged.items()}
                staged = {k: [] for k in staged}
                fn = train_block if step >= cfg.start_steps else insert_only
                state, buf, metrics = fn(state, buf, block)
                if metrics and step % 1000 == 0:
                    row = {"step": step, **{k: float(v) for k, v in metrics.items()}}
                    row["train_return_last10"] = float(np.mean(recent)) if recent else None
                    metric_rows.append(row)
                bar.update(cfg.update_every)
            if step % cfg.eval_every == 0 or step == cfg.steps:
                result = evaluator(stack([state.actor]))
                bar.set_description(f"return {result.returns.mean():.0f}")
                eval_rows.append(
                    {
                        "step": step,
                        "return_mean": float(result.returns.mean()),
                        "return_std": float(result.returns.std()),
                        "length_mean": float(result.lengths.mean()),
                        "wall_s": round(time.perf_counter() - t_block, 2),
                    }
                )
                _write_evaluations(cfg, out, task, spec, state.actor, eval_rows, metric_rows)
            if step % cfg.checkpoint_every == 0 or step == cfg.steps:
                meta = {
                    "step": step,
                    "episode": episode + 1,
                    "eval": eval_rows,
                    "metrics": metric_rows,
                }
                run.save((state, buf), meta)
    finally:
        bar.close()
        env.close()
        evaluator.close()
    return eval_rows


def export_run(
    run_dir: str | Path, out: str | Path, which: Literal["best", "last"] = "best"
) -> Path:
    """Export an expert run's actor as a ``poil-policy/1`` file of one member: the best
    evaluation's or the latest checkpoint's. A run trained before kept its best actor as
    ``poil-actor/1``: it is read back and written in the new format (the same weights)."""
    import shutil

    from poil.data.policy_file import FORMAT
    from poil.expert.export import actor_params, export_actor

    run_dir = Path(run_dir)
    run = RunDir(run_dir, "an expert run")
    record = run.record()
    if run.policies_path("last").exists() or (
        record is not None and "dataset" in record.get("config", {})
    ):
        raise ValueError(
            f"{run_dir}: a `poil train` run, not an expert run: use `poil export {run_dir} "
            "--out FILE.npz` (its policies, in the poil-policy/1 format)"
        )
    record = run.required_record()
    cfg = ExpertConfig(
        **{k: tuple(v) if isinstance(v, list) else v for k, v in record["config"].items()}
    )
    _, spec, algo, acfg, hp, stats = _setup(cfg)
    made = {"provenance": _made_by(run), "exported_from": str(run_dir)}
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    if which == "best":
        best = run_dir / BEST_ACTOR
        if not best.exists():
            raise FileNotFoundError(f"{best}: no evaluated actor yet (or use --which last)")
        with np.load(best, allow_pickle=False) as z:
            fmt = str(z["format"]) if "format" in z.files else None
        if fmt == FORMAT:
            shutil.copyfile(best, out)
            return Path(out)
        step = _best_step(run)
        return export_actor(
            cfg, spec, actor_params(best, spec), out, which="best", step=step, **made
        )
    template = (
        algo.init(jax.random.PRNGKey(0), acfg, hp, stats),
        _empty_buffer(cfg.buffer_size, spec.obs_dim, spec.act_dim),
    )
    (state, _), meta = load_checkpoint(run.checkpoint_path, template)
    return export_actor(cfg, spec, state.actor, out, which="last", step=meta["step"], **made)


def _best_step(run: RunDir) -> int | None:
    """The step of the evaluation whose actor ``best_actor.npz`` holds: the last one that
    matched the best return so far (the rule :func:`_write_evaluations` keeps it by)."""
    best, step = -np.inf, None
    for row in run.eval_rows() if run.eval_path.exists() else []:
        if float(row["return_mean"]) >= best:
            best, step = float(row["return_mean"]), int(float(row["step"]))
    return step
