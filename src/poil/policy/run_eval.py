"""Evaluate a run directory's latest or best policies (``poil eval --run``): from its policy
files, or, for a run made before poil kept them, from its dataset and checkpoint."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any, NamedTuple

from poil.data.policy_file import read_policies
from poil.envs.tasks import get_task
from poil.evaluate.rollout import Evaluator
from poil.io import atomic_write_text, json_text
from poil.policy import Policy, evaluate_policies, load_policy, member_result
from poil.training.checkpoint import load_checkpoint
from poil.training.run import TrainConfig, prepare_data, trainer_for
from poil.training.run_dir import RunDir


class LoadedRun(NamedTuple):
    """A run directory's config, data and trainer, with its latest checkpoint's state."""

    cfg: TrainConfig
    task: Any
    data: Any
    trainer: Any
    members: list
    spec: Any
    state: Any
    meta: dict[str, Any]


def load_run(run_dir: Path) -> LoadedRun:
    """Rebuild a run from its record (its data, trainer and members) and load the latest
    checkpoint into it."""
    run = RunDir(run_dir)
    record = run.required_record()
    cfg = TrainConfig.from_json(record["config"])
    task = get_task(cfg.task)
    data = prepare_data(cfg, task, record)
    trainer, members, spec = trainer_for(cfg, data, task, run)
    state, meta = load_checkpoint(run.checkpoint_path, trainer.init())
    return LoadedRun(cfg, task, data, trainer, members, spec, state, meta)


def load_run_policies(run_dir: Path) -> tuple[TrainConfig, Any, Any, list[Policy]]:
    """A run directory's config, task, data (checked to be the data it was trained on) and each
    member's latest policy, without building its trainer."""
    run = RunDir(run_dir)
    record = run.required_record()
    cfg = TrainConfig.from_json(record["config"])
    task = get_task(cfg.task)
    data = prepare_data(cfg, task, record)
    _, meta = read_policies(run.policies_path("last"))
    return cfg, task, data, [load_policy(run_dir, member=m) for m in range(len(meta["members"]))]


def evaluate_run(
    run_dir: Path,
    episodes: int = 10,
    eval_seed: int | None = None,
    which: str = "last",
    deterministic: bool = True,
) -> dict[str, Any]:
    """Roll out every member of the run's latest (or best) policies and keep the result in the
    run directory. Its policy files need no dataset; a run made before poil kept them is
    rebuilt from its dataset and checkpoint."""
    if RunDir(run_dir).policies_path("last").exists() or which == "best":
        out = evaluate_policies(
            run_dir, episodes, eval_seed, which=which, deterministic=deterministic
        )
        out["run"] = str(run_dir)
        return _write_latest(run_dir, out)
    cfg, task, _, trainer, members, spec, state, meta = load_run(run_dir)
    seed = cfg.eval_seed if eval_seed is None else eval_seed
    evaluator = Evaluator(
        task,
        spec,
        len(members),
        episodes,
        seed,
        deterministic=deterministic,
        policy=trainer.act_fn(deterministic),
    )
    try:
        result = evaluator(trainer.policy_params(state))
    finally:
        evaluator.close()
    out = {
        "run": str(run_dir),
        "step": meta["step"],
        "episodes": episodes,
        "eval_seed": seed,
        "members": [
            {"seed": m.seed, "hparams": m.hparams, **member_result(task, result, i)}
            for i, m in enumerate(members)
        ],
        "reference_scores": task.reference_scores,
    }
    return _write_latest(run_dir, out)


def _write_latest(run_dir: Path, out: dict[str, Any]) -> dict[str, Any]:
    text = json_text(out, indent=2)
    try:
        atomic_write_text(RunDir(run_dir).eval_latest_path, text)
    except OSError as e:  # a read-only run: the evaluation is kept, on screen
        print(
            f"poil: could not write {RunDir(run_dir).eval_latest_path} ({e.strerror}); the result "
            "is printed below",
            file=sys.stderr,
        )
        out["written"] = False
    return out
