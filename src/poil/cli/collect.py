"""``poil collect`` and ``poil expert train | export``: demonstrations from an expert
policy, and experts of your own."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from typing import Annotated, Literal

import tyro

from poil.cli.data_root import DataRoot
from poil.cli.task_flag import RawEnv, task_name
from poil.cli.train import fields_of
from poil.expert.config import ExpertConfig
from poil.validation import require_int


@dataclass(frozen=True)
class CollectArgs(DataRoot):
    """Roll an expert policy out and write the demonstrations as a Minari dataset."""

    expert: str
    """Expert weights (.npz, formats in ../shared/experts/*/README.md)."""
    task: str
    """Task name (see `poil train --help`)."""
    raw_env: bool = dataclasses.field(default=False, kw_only=True)
    """Keep a gymnasium id given to --task as gymnasium registers it instead of the poil task
    it is the environment of (see `poil train --help`)."""
    out: str
    """Minari dataset id to write, e.g. poil/hopper/expert-v0, or a path ending in .npz for
    poil's one-file npz format."""
    episodes: int = 10
    """Episodes to roll out."""
    actions: Literal["sample", "mean"] = "mean"
    """'mean': deterministic expert actions; 'sample': from the expert's Gaussian, clipped."""
    seed: int = 0
    """Episode i resets with seed + i; its action noise uses default_rng([seed, i])."""
    workers: int = 1
    """Parallel rollout processes."""
    overwrite: bool = False
    """Replace an existing dataset with the same id."""
    progress: bool = True
    """Show a progress bar."""

    def validate(self) -> None:
        require_int("episodes", self.episodes, 1)
        require_int("seed", self.seed, 0)
        require_int("workers", self.workers, 1)


@dataclass(frozen=True)
class ExpertTrainArgs(RawEnv, ExpertConfig):
    """Train an expert with TD3 or SAC (poil.expert.td3 / .sac) for any task; resumable."""

    out: str = dataclasses.field(kw_only=True)
    """Run directory (its record, evaluations, learning curve, best actor and checkpoint)."""
    resume: bool = False
    """Continue the run in --out from its last checkpoint."""
    progress: bool = True
    """Show a progress bar."""

    def config(self) -> ExpertConfig:
        fields = fields_of(self, ExpertConfig)
        return ExpertConfig(**{**fields, "task": task_name(self.task, self.raw_env)})


@dataclass(frozen=True)
class ExpertExportArgs:
    """Export an expert run's actor as a poil-policy/1 file (the format of `poil export`), read
    by `poil collect --expert`, `poil eval --policy` and poil.load_policy."""

    run: Annotated[str, tyro.conf.Positional]
    """Expert run directory."""
    out: str
    """Output .npz path."""
    which: Literal["best", "last"] = "best"
    """best: the actor of the best evaluation so far; last: the latest checkpoint's."""


def run_collect(args: CollectArgs) -> None:
    from poil.data.collect import collect, collect_npz

    task = task_name(args.task, args.raw_env, announce=True)
    how = {
        "episodes": args.episodes,
        "actions": args.actions,
        "seed": args.seed,
        "workers": args.workers,
        "progress": args.progress,
        "overwrite": args.overwrite,
    }
    if args.out.endswith(".npz"):
        path = collect_npz(args.expert, task, args.out, **how)
    else:
        path = collect(args.expert, task, dataset_id=args.out, root=args.data_root, **how)
    print(path)
    print(returns_line(path))


def returns_line(path: object) -> str:
    """What a collection gave: its episodes' return, mean ± std (over episodes), min and max."""
    from poil.data.loaders import load_dataset

    returns = load_dataset(str(path)).episode_returns()
    return (
        f"{len(returns)} episodes: return {returns.mean():.1f} ± {returns.std():.1f} (std over "
        f"episodes), min {returns.min():.1f}, max {returns.max():.1f}"
    )


def run_expert_train(args: ExpertTrainArgs) -> None:
    from poil.expert.train import train_expert

    task_name(args.task, args.raw_env, announce=True)
    rows = train_expert(args.config(), args.out, resume=args.resume, progress=args.progress)
    print(json.dumps(rows[-1] if rows else {}))


def run_expert_export(args: ExpertExportArgs) -> None:
    from poil.expert.train import export_run

    print(export_run(args.run, args.out, args.which))
