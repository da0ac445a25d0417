"""A training run: config -> run directory (:mod:`poil.training.run_dir`) with checkpoints,
metrics, evaluations and a summary. An interrupted run resumed with ``resume=True`` ends with the
same files and numbers as an uninterrupted one.
"""

from __future__ import annotations

import dataclasses
import itertools
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from poil.algos import get_algorithm
from poil.algos.base import Algorithm
from poil.compile_cache import ENV_VAR as CACHE_VAR
from poil.compile_cache import cache_dir, enable_compile_cache
from poil.data.dataset import ExpertDataset
from poil.data.loaders import load_dataset
from poil.devices import CpuLayout, current_layout
from poil.envs.tasks import Task, env_spaces, get_task
from poil.evaluate.rollout import Evaluator, evaluation_steps
from poil.nets.policy import PolicySpec, clamped_actions_warning
from poil.provenance import provenance
from poil.training.config import (
    Member,
    TrainConfig,
    config_differences,
)
from poil.training.loop import Trainer
from poil.training.policy_keeper import PolicyKeeper
from poil.training.run_dir import RunDir, RunExistsError
from poil.training.sinks import Sinks, check_log
from poil.training.summary import (
    collapse_warning,
    collapsed_members,
    evaluation_rows,
    summarize,
)
from poil.types import DataStats

CHECKPOINT_EVERY_S = 300.0
"""Longest stretch of training between checkpoints (big groups run minutes per chunk)."""


def expand_members(algo: Algorithm, cfg: TrainConfig) -> list[Member]:
    """Seeds x the grid of the algorithm's traced hyper-parameters (its defaults where unset),
    as a list of members; their hyper-parameters under the record's names."""
    grid = cfg.params.grid()
    seeds = range(cfg.seed_offset, cfg.seed_offset + cfg.seeds)
    return [
        Member(seed, dict(zip(grid, combo, strict=True)))
        for combo in itertools.product(*grid.values())
        for seed in seeds
    ]


def check_config(cfg: TrainConfig) -> Algorithm:
    """Every argument of ``cfg`` (ranges, choices, the algorithm's own hyper-parameters and
    options), before anything is read or written; returns the algorithm."""
    cfg.validate()
    return get_algorithm(cfg.algo)


def make_algo_config(algo: Algorithm, cfg: TrainConfig, spec: PolicySpec) -> Any:
    return algo.make_config(spec, **cfg.params.chosen_options())


class DataChangedError(RunExistsError):
    """The data a run directory was trained on is not the data at its path now."""


def prepare_data(
    cfg: TrainConfig,
    task: Task,
    recorded: dict[str, Any] | None = None,
    given: ExpertDataset | None = None,
):
    """The selected, validated data of ``cfg`` (read from ``cfg.dataset``, or ``given``, data
    already in memory that ``cfg.dataset`` names); with ``recorded`` (a run's record), it
    must be the data that run was trained on (same content: ``ExpertDataset.digest``)."""
    source = given if given is not None else load_dataset(cfg.dataset)
    data = source.select(traj=cfg.traj, demos=cfg.demos)
    data.validate_for(task)
    expected = (recorded or {}).get("data", {}).get("sha256")
    if expected is not None and (found := data.digest()) != expected:
        raise DataChangedError(
            f"{cfg.dataset}: the data changed since the run was made (sha256 of the selected "
            f"arrays {found[:16]}..., the run recorded {expected[:16]}...); train a new run "
            "(another --out) or put the original data back"
        )
    return data


def data_stats(cfg: TrainConfig, data: ExpertDataset, task: Task) -> DataStats:
    _, _, low, high = env_spaces(task)
    if cfg.normalize_obs:
        mean, std = data.obs_stats()
    else:
        mean, std = np.zeros(data.obs_dim, np.float32), np.ones(data.obs_dim, np.float32)
    return DataStats(*(jnp.asarray(x, jnp.float32) for x in (mean, std, low, high)))


def policy_spec(cfg: TrainConfig, obs_dim: int, act_dim: int) -> PolicySpec:
    """The policy shape and head ``cfg`` describes, for these dimensions."""
    return PolicySpec(
        obs_dim,
        act_dim,
        tuple(cfg.hidden),
        cfg.head,
        cfg.log_std_min,
        cfg.log_std_max,
        cfg.tanh_eps,
        cfg.log_std,
        cfg.activation,
        cfg.init,
    )


def trainer_for(
    cfg: TrainConfig, data: ExpertDataset, task: Task, run: RunDir | None = None
) -> tuple[Trainer, list[Member], PolicySpec]:
    """The trainer, its members and the policy spec that ``cfg`` describes for ``data``
    (with ``run``, the algorithm's prepared data is cached in the run directory)."""
    algo = get_algorithm(cfg.algo)
    spec = policy_spec(cfg, data.obs_dim, data.act_dim)
    members = expand_members(algo, cfg)
    hps = [algo.hparams(m.hparams) for m in members]
    arrays = {
        "observations": data.observations,
        "actions": data.actions,
        "next_observations": data.next_observations,
        "rewards": data.rewards,
        "terminations": data.terminations.astype(np.float32),
    }
    trainer = Trainer(
        algo,
        make_algo_config(algo, cfg, spec),
        hps,
        [m.seed for m in members],
        arrays,
        data_stats(cfg, data, task),
        cfg.batch_size,
        prepare_cache=None if run is None else run.prepared_path,
    )
    return trainer, members, spec


class TrainingInterrupted(KeyboardInterrupt):
    """Ctrl-C (SIGINT) stopped ``train``: the step it had reached, of how many, and the step
    of the run's last checkpoint (None: none yet), from which ``resume=True`` goes on."""

    def __init__(self, run_dir: Path, step: int, steps: int, checkpoint: int | None) -> None:
        self.run_dir, self.step, self.steps, self.checkpoint = run_dir, step, steps, checkpoint
        saved = "no checkpoint yet" if checkpoint is None else f"last checkpoint: step {checkpoint}"
        super().__init__(f"interrupted at step {step} of {steps} ({saved}, in {run_dir})")


@dataclasses.dataclass
class _Position:
    """How far a run has trained, and the step of its last checkpoint (None: none yet)."""

    step: int = 0
    saved: int | None = None


def train(
    cfg: TrainConfig,
    out: str | Path | None = None,
    *,
    resume: bool = False,
    progress: bool = True,
    stop_after: int | None = None,
    checkpoint_every_s: float = CHECKPOINT_EVERY_S,
    log: str = "none",
    on_checkpoint: Callable[[], None] | None = None,
    data: ExpertDataset | None = None,
) -> dict[str, Any] | None:
    """Train, evaluate and summarise; returns the summary (None if stopped by ``stop_after``).
    ``data``: the demonstrations in memory (``cfg.dataset`` then only names them; a resumed run
    is refused unless they are the data it started on).
    ``log``: also send the scalars to "tensorboard" or "wandb" (``poil.training.sinks``).
    ``on_checkpoint``: called after every checkpoint and after the summary is written (a Ray
    worker copies the run directory to storage there).

    A checkpoint is written at every evaluation and, between evaluations, at the first chunk
    boundary ``checkpoint_every_s`` seconds after the last one (wall time only decides when
    state is saved, never what is computed). ``stop_after`` ends the process's work after that
    many steps (as if interrupted), leaving a resumable checkpoint; tests and schedulers use it.
    A run (finished or not) given its own config with a larger ``steps`` and ``resume`` is
    extended from its last checkpoint (a smaller ``steps`` is refused). Ctrl-C raises
    ``TrainingInterrupted``. The persistent compilation cache is turned on
    (:func:`poil.compile_cache.enable_compile_cache`: ``POIL_COMPILE_CACHE=off`` keeps it off).
    """
    algo = check_config(cfg)  # a bad argument fails before any data is read
    check_log(log)
    enable_compile_cache()
    task = get_task(cfg.task)
    run = RunDir(out if out is not None else cfg.default_run_dir())
    record = run.record()
    recorded = None if record is None else TrainConfig.from_json(record["config"])
    extending = _extends(run, recorded, cfg, resume)
    same = None if recorded is None else (recorded == cfg or extending)
    differences = () if recorded is None else config_differences(recorded, cfg)
    finished = run.is_finished() and not extending
    run.check(same, resume, finished=finished, differences=differences)
    if record is not None and finished:
        prepare_data(cfg, task, record, data)  # refused if the data changed, as a resume is
        return run.read_summary()
    if record is not None:
        _check_layout(record, run)

    data = prepare_data(cfg, task, record, data)  # checked before the run directory is made
    if cfg.head == "tanh" and algo.scores_expert_actions:
        _, _, low, high = env_spaces(task)
        warning = clamped_actions_warning(
            2.0 * (data.actions - low) / (high - low) - 1.0, cfg.tanh_eps
        )
        if warning is not None:
            print(f"poil: warning: {warning}", file=sys.stderr)
    run.create()
    if progress:
        print(f"poil: run directory {run.path}", file=sys.stderr)
    where = _Position()
    with run.locked():
        if extending:
            assert record is not None and recorded is not None
            longer = record.get("extended_from_steps", []) + [recorded.steps]
            run.extend({**record, "config": cfg.to_json(), "extended_from_steps": longer})
        try:
            return _train(
                cfg,
                task,
                data,
                run,
                progress,
                stop_after,
                checkpoint_every_s,
                log,
                on_checkpoint,
                where,
            )
        except KeyboardInterrupt:
            raise TrainingInterrupted(run.path, where.step, cfg.steps, where.saved) from None


def _extends(run: RunDir, recorded: TrainConfig | None, cfg: TrainConfig, resume: bool) -> bool:
    """Whether ``cfg`` extends the run recorded in ``run``: its config with a larger ``steps``,
    given ``resume``. Fewer steps, or more without ``resume``, are refused."""
    if recorded is None or recorded == cfg or dataclasses.replace(recorded, steps=cfg.steps) != cfg:
        return False
    if cfg.steps < recorded.steps:
        raise RunExistsError(
            f"{run.path} holds this run with --steps {recorded.steps}: --steps {cfg.steps} would "
            "shorten it, and a run is only ever extended (use another --out)"
        )
    if not resume:
        raise RunExistsError(
            f"{run.path} holds this run with --steps {recorded.steps}: pass --resume to extend "
            f"it to {cfg.steps} steps from its last checkpoint (or use another --out)"
        )
    return True


def _check_layout(record: dict[str, Any], run: RunDir) -> None:
    """A run goes on in the layout it started in (another would give other numbers)."""
    if not record.get("layout"):
        return  # a run made before poil recorded it
    recorded, here = CpuLayout.from_json(record["layout"]), current_layout()
    if here is not None and here != recorded:
        raise RunExistsError(
            f"{run.config_path}: layout: the run started with {recorded.describe()}, this "
            f"process has {here.describe()}: resume it with `poil train --resume` (which "
            "takes the recorded layout) or call poil.devices.apply_layout first"
        )


def _evaluation_scalars(
    task: Task, rows: list[dict[str, Any]]
) -> list[tuple[int, int, float, float | None, float]]:
    """(step, member, mean return, its normalised score, mean length) of each evaluation in
    ``rows`` (``evaluation_rows``'), in step and member order: what the scalar sinks get, live and
    when a resumed run rewrites them."""
    by_key: dict[tuple[int, int], list[dict[str, Any]]] = {}
    for r in rows:
        by_key.setdefault((r["step"], r["member"]), []).append(r)
    out = []
    for (step, member), rs in sorted(by_key.items()):
        mean_return = float(np.mean([r["return"] for r in rs]))
        score = task.normalized_score(mean_return)
        length = float(np.mean([r["length"] for r in rs]))
        out.append((step, member, mean_return, None if score is None else float(score), length))
    return out


def _unevaluated_steps(evals: list[int], step: int, eval_rows: list[dict[str, Any]]) -> str:
    """The line that says which of the schedule's steps up to ``step`` (where a resumed run
    goes on) have no evaluation (a run extended to more steps, whose dense window moved), or
    "" when every one has."""
    done = {r["step"] for r in eval_rows}
    missing = [s for s in evals if s <= step and s not in done]
    if not missing:
        return ""
    return (
        f"poil: note: the evaluation schedule of this run's length holds step(s) "
        f"{', '.join(map(str, missing))}, which the run went past without evaluating (it goes "
        f"on from step {step}): they stay without an evaluation"
    )


def _run_record(
    cfg: TrainConfig, trainer: Trainer, members: list[Member], task: Task, data: ExpertDataset
) -> dict[str, Any]:
    """What the run's record holds: the config, the members, the task and the data."""
    return {
        "config": cfg.to_json(),
        "algo_config": repr(trainer.config),
        "members": [dataclasses.asdict(m) for m in members],
        "env_id": task.env_id,
        "max_episode_steps": task.max_episode_steps,
        "reference_scores": task.reference_scores,
        "data": {
            "source": data.source,
            "selection": data.selection,
            "transitions": data.num_transitions,
            "episodes": data.num_episodes,
            "episode_returns": [float(r) for r in data.episode_returns()],
            "sha256": data.digest(),
        },
        **provenance(),
    }


def _start(trainer: Trainer, run: RunDir) -> tuple[Any, int, list, list]:
    """(state, step, metrics rows, evaluation rows): fresh, or the run's checkpoint."""
    state = trainer.init()
    if (restored := run.load(state)) is None:
        return state, 0, [], []
    state, meta = restored
    return jax.tree.map(jnp.asarray, state), meta["step"], meta["metrics"], meta["eval"]


def _run_chunk(
    trainer: Trainer, state: Any, steps: int, bar: Any, first: bool, progress: bool, n: int
) -> tuple[Any, dict[str, Any], float]:
    """One jitted call of ``steps`` updates: (state, metrics, seconds). The first compiles,
    and the progress bar says so."""
    if first and progress:
        bar.write(_compiling_line(n, jax.config.jax_compilation_cache_dir), file=sys.stderr)
    t0 = time.perf_counter()
    state, metrics = trainer.run(state, steps)
    dt = time.perf_counter() - t0
    if first and progress:
        bar.write(f"poil: first chunk, compilation included: {dt:.1f} s", file=sys.stderr)
    bar.set_postfix_str(f"{steps / dt:,.0f} steps/s/member", refresh=False)
    bar.update(steps)
    return state, metrics, dt


def _train(
    cfg: TrainConfig,
    task: Task,
    data: ExpertDataset,
    run: RunDir,
    progress: bool,
    stop_after: int | None,
    checkpoint_every_s: float,
    log: str = "none",
    on_checkpoint: Callable[[], None] | None = None,
    where: _Position | None = None,
) -> dict[str, Any] | None:
    """``train`` once the run directory is this process's (locked); ``where`` follows its
    progress (for the message of an interruption)."""
    where = where if where is not None else _Position()
    saved = on_checkpoint or (lambda: None)
    run_dir = run.path
    trainer, members, spec = trainer_for(cfg, data, task, run)
    run.write_record(_run_record(cfg, trainer, members, task, data))
    if trainer.prepare_s is not None:  # what a deadline check adds for a group not yet started
        run.append_timing({"prepare_s": round(trainer.prepare_s, 4)})

    state, step, metrics_rows, eval_rows = _start(trainer, run)
    where.step, where.saved = step, (step or None)
    evals = evaluation_steps(cfg.steps, cfg.eval_every, cfg.eval_dense_every, cfg.eval_dense_window)
    if note := _unevaluated_steps(evals, step, eval_rows):
        print(note, file=sys.stderr)
    boundaries = sorted(set(evals) | set(range(cfg.chunk, cfg.steps + 1, cfg.chunk)) | {cfg.steps})
    evaluator = Evaluator(
        task, spec, len(members), cfg.eval_episodes, cfg.eval_seed, policy=trainer.act_fn()
    )
    bar = _progress(cfg.steps, step, progress)
    saved_step, saved_at = step, time.monotonic()
    compiled = False
    policies = PolicyKeeper(run, cfg, task, spec, members, eval_rows)
    sinks = Sinks(log, run_dir, len(members), cfg.to_json())
    sinks.restore(metrics_rows, _evaluation_scalars(task, eval_rows))
    warned = bool(collapsed_members(metrics_rows, cfg.log_std_max, set(evals)))  # said before

    def save() -> None:
        nonlocal saved_step, saved_at
        run.save(state, {"step": step, "metrics": metrics_rows, "eval": eval_rows})
        where.saved = step
        policies.save(trainer.policy_params(state), step)
        run.write_records(metrics_rows, eval_rows)
        saved_step, saved_at = step, time.monotonic()
        saved()

    try:
        for end in boundaries:
            if end <= step:
                continue
            if stop_after is not None and step >= stop_after:
                if saved_step != step:
                    save()
                return None
            state, chunk_metrics, dt = _run_chunk(
                trainer, state, end - step, bar, not compiled, progress, len(members)
            )
            compiled = True
            for m in range(len(members)):
                row = {"step": end, "member": m}
                row.update({k: float(v[m]) for k, v in chunk_metrics.items()})
                metrics_rows.append(row)
                sinks.metrics(row)
            step = where.step = end
            timing = {"step": step, "train_s": round(dt, 4)}
            if step in evals:
                t0 = time.perf_counter()
                params = trainer.policy_params(state)
                result = evaluator(params)
                timing["eval_s"] = round(time.perf_counter() - t0, 4)
                new_rows = evaluation_rows(task, members, step, result)
                eval_rows.extend(new_rows)
                for scalars in _evaluation_scalars(task, new_rows):
                    sinks.evaluation(*scalars)
                policies.evaluated(params, result.returns.mean(axis=1))
                bar.set_description(f"return {result.returns.mean():.0f}")
                save()
                warned = _say_collapse(bar, cfg, metrics_rows, set(evals), warned)
            elif time.monotonic() - saved_at >= checkpoint_every_s:
                save()
            sinks.flush()
            run.append_timing(timing)
    finally:
        bar.close()
        evaluator.close()
        sinks.close()

    summary = {**summarize(cfg, task, members, eval_rows, metrics_rows), **provenance()}
    run.write_summary(summary)
    saved()
    return summary


def _say_collapse(
    bar: Any, cfg: TrainConfig, rows: list[dict[str, Any]], evaluated: set[int], said: bool
) -> bool:
    """Print POIL's collapse warning the first time the metrics ``rows`` at ``evaluated``
    steps show it (``said``: already printed); returns whether it has been printed."""
    if said or not (found := collapsed_members(rows, cfg.log_std_max, evaluated)):
        return said
    bar.write(f"poil: warning: {collapse_warning(found, cfg.log_std_max)}", file=sys.stderr)
    return True


def _compiling_line(members: int, cache: str | None) -> str:
    """What the first chunk says while it compiles, with JAX's compilation cache ``cache``."""
    if cache:
        where = f"cached in {cache}: an identical run compiles from it"
    elif (value := os.environ.get(CACHE_VAR)) is not None and cache_dir() is None:
        where = f"no compilation cache: {CACHE_VAR}={value} turns it off"
    else:  # JAX was told to keep none by other means
        where = "no compilation cache"
    return f"poil: compiling the training program for {members} member(s) ({where})"


def _progress(total: int, initial: int, enabled: bool):
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, disable=not enabled, unit="step", dynamic_ncols=True)
