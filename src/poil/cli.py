"""The ``poil`` command: train, eval, export, collect, bench, reproduce, status, table, compare,
plot; and ``poil expert train | export`` for experts of your own (``poil expert --help``)."""

from __future__ import annotations

import dataclasses
import json
import shlex
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import tyro

from poil.expert.config import ExpertConfig
from poil.train.config import RunSettings, TrainConfig
from poil.validation import ConfigError, require_int


def fields_of(obj: object, cls: type) -> dict:
    """``obj``'s values of the dataclass ``cls``'s fields (``obj`` an instance of a subclass)."""
    return {f.name: getattr(obj, f.name) for f in dataclasses.fields(cls)}


@dataclass(frozen=True)
class RunOutput:
    """Where a training run goes and how it reports."""

    out: str | None = None
    """Run directory (default: runs/<algo>_<task>_<selection>_<config hash>)."""
    resume: bool = False
    """Continue an interrupted run in --out from its last checkpoint."""
    progress: bool = True
    """Show a progress bar."""
    log: Literal["none", "tensorboard", "wandb"] = "none"
    """Also send the scalars (the metrics file is always written) to TensorBoard event files in the
    run directory, or to Weights & Biases (offline unless WANDB_MODE=online)."""


@dataclass(frozen=True)
class TrainArgs(RunOutput, TrainConfig):
    """Train on expert demonstrations; seeds x hyper-parameters train as one program. This form
    takes every algorithm's fields under their shared names (--lam is POIL's BC weight, O-DICE's
    Lambda and MCNN's distance scale); `poil train NAME --help` shows one algorithm's own fields,
    names and defaults (NAME: bc, bc_ent, bc_mse, dpo, iq_learn, mcnn, odice, orpo, poil, rrhf,
    simpo, slic_hf, valuedice)."""

    def config(self) -> TrainConfig:
        return TrainConfig(**fields_of(self, TrainConfig))


@dataclass(frozen=True)
class AlgorithmTrainArgs(RunOutput, RunSettings):
    """``poil train NAME``: the run's settings plus one algorithm's own fields (added by
    :func:`algorithm_args`); the same ``TrainConfig`` as ``poil train --algo NAME``."""

    def config(self) -> TrainConfig:
        from poil.algos.fields import FIELDS

        own = {}
        for f in FIELDS[self.algo]:  # type: ignore[attr-defined]
            value, default = getattr(self, f.flag), (f.default,) if f.traced else f.default
            # The default stays unset, as in `--algo NAME`: one run directory for both forms.
            own[f.name] = None if value == default else value
        return TrainConfig(algo=self.algo, **fields_of(self, RunSettings), **own)  # type: ignore[attr-defined]

    def validate(self) -> None:
        self.config().validate()


def algorithm_args(name: str) -> type[AlgorithmTrainArgs]:
    """The arguments of ``poil train NAME``: :class:`AlgorithmTrainArgs` with the algorithm's
    hyper-parameters (several values each: members of one program) and options."""
    from poil.algos.fields import FIELDS

    own = [
        (f.flag, Annotated[tuple[float, ...] if f.traced else f.kind, tyro.conf.arg(help=f.help)],
         dataclasses.field(default=(f.default,) if f.traced else f.default))
        for f in FIELDS[name]
    ]  # fmt: skip
    doc = f"Train {name} on expert demonstrations; seeds x hyper-parameters train as one program."
    return dataclasses.make_dataclass(
        f"Train_{name}", own, bases=(AlgorithmTrainArgs,), frozen=True,
        namespace={"algo": name, "__doc__": doc},
    )  # fmt: skip


@dataclass(frozen=True)
class EvalArgs:
    """Evaluate a run directory's policies, or an exported policy file, and print a table (no
    dataset needed)."""

    run: str | None = None
    """Run directory written by `poil train` (every member)."""
    policy: str | None = None
    """A poil-policy/1 file (`poil export`), instead of --run."""
    task: str | None = None
    """The task to evaluate on (default: the one the policy was trained on)."""
    episodes: int = 10
    """Evaluation episodes per member."""
    eval_seed: int | None = None
    """First evaluation seed (default: the run's)."""
    which: Literal["last", "best"] = "last"
    """last: the latest checkpoint's policies; best: each member's best-evaluated one."""
    stochastic: bool = False
    """Sampled actions (fresh noise at every step) instead of the deterministic ones."""
    json: bool = False
    """Print the evaluation as JSON instead of the table."""
    video: str | None = None
    """Write an MP4 per member into this folder (its first --video-episodes episodes, rendered
    offscreen; MUJOCO_GL=egl unless set)."""
    video_episodes: int = 1
    """Episodes per member in each video."""

    def validate(self) -> None:
        require_int("video_episodes", self.video_episodes, 1)
        if self.video is not None:
            from poil.evaluate.video import check_video

            check_video()
        if (self.run is None) == (self.policy is None):
            raise ConfigError("eval: expected one of --run RUN or --policy FILE")
        if self.run is not None and self.task is not None:
            raise ConfigError("--task: only with --policy (a run evaluates on its own task)")
        require_int("episodes", self.episodes, 1)
        require_int("eval_seed", self.eval_seed, 0, optional=True)


@dataclass(frozen=True)
class ExportArgs:
    """Export one member's policy of a `poil train` run as a self-contained poil-policy/1 file
    (plain arrays), read by poil.load_policy, `poil eval --policy` and `poil collect --expert`."""

    run: Annotated[str, tyro.conf.Positional]
    """Run directory written by `poil train`."""
    out: str
    """Output .npz path."""
    member: int | None = None
    """Member index (default: 0, or the one --seed names)."""
    seed: int | None = None
    """The member with this seed (with several hyper-parameter settings, use --member)."""
    which: Literal["last", "best"] = "last"
    """last: the latest checkpoint's policy; best: the member's best-evaluated one."""

    def validate(self) -> None:
        require_int("member", self.member, 0, optional=True)
        if not self.out.endswith(".npz"):
            raise ConfigError(f"--out: expected a path ending in .npz, got {self.out!r}")


@dataclass(frozen=True)
class CollectArgs:
    """Roll an expert policy out and write the demonstrations as a Minari dataset."""

    expert: str
    """Expert weights (.npz, formats in ../shared/experts/*/README.md)."""
    task: str
    """Task name (see `poil train --help`)."""
    out: str
    """Minari dataset id to write, e.g. poil/hopper/expert-v0, or a path ending in .npz for
    poil's one-file npz format."""
    episodes: int = 10
    """Episodes to roll out."""
    actions: Literal["sample", "mean"] = "mean"
    """'mean': deterministic expert actions; 'sample': from the expert's Gaussian, clipped."""
    seed: int = 0
    """Episode i resets with seed + i; its action noise uses default_rng([seed, i])."""
    root: str | None = None
    """Minari root to write into (default: MINARI_DATASETS_PATH or ~/.minari/datasets)."""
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
class BenchArgs:
    """Measure training, evaluation, collection and start-up on this machine (see poil.bench)."""

    json: bool = False
    """Print one JSON object instead of one line per figure."""
    peer: tuple[str, ...] = ()
    """PyTorch peer scripts: peer_torch_poil.py (eager, one member) and/or peer_torch_vmap.py
    (torch.func.vmap ensemble); each defaults to its file in ../shared/bench."""
    members: tuple[int, ...] = (1, 3, 27)
    """Member counts of the training figures (the last is the one the peers are held to)."""
    experts: str | None = None
    """Expert folder for the collection figures (door; default ../shared/experts, else the
    embedded Hopper expert)."""


@dataclass(frozen=True)
class ExpertTrainArgs(ExpertConfig):
    """Train an expert with TD3 or SAC (poil.expert.td3 / .sac) for any task; resumable."""

    out: str = dataclasses.field(kw_only=True)
    """Run directory (its record, evaluations, learning curve, best actor and checkpoint)."""
    resume: bool = False
    """Continue the run in --out from its last checkpoint."""
    progress: bool = True
    """Show a progress bar."""

    def config(self) -> ExpertConfig:
        return ExpertConfig(**fields_of(self, ExpertConfig))


@dataclass(frozen=True)
class ExpertExportArgs:
    """Export an expert run's actor as a poil-actor/1 npz that `poil collect` reads."""

    run: Annotated[str, tyro.conf.Positional]
    """Expert run directory."""
    out: str
    """Output .npz path."""
    which: Literal["best", "last"] = "best"
    """best: the actor of the best evaluation so far; last: the latest checkpoint's."""


@dataclass(frozen=True)
class ExperimentArgs:
    """What names one experiment's results: the experiment, its scale, the results directory."""

    experiment: Annotated[str, tyro.conf.Positional]
    """The paper's table1, table2, table3, table4 or fig2; beyond it, table1_heads (both policy
    heads), table1_prefs and table1_prefs_reading (the preference-loss family, under R0 and
    the chosen reading), table1_tqc (the TQC experts' data),
    readings (the paper's unstated choices), table1_reading, table3_reading, table4_reading,
    fig2_reading (the chosen reading), table3_negative (its mean negative detached),
    table1_reading_h1, table3_reading_h1 (the first choice, H1) and table1_mechanism (H1's
    POIL with its negative's gradient stopped; docs/reproducing.md)."""
    scale: Literal["smoke", "reduced", "full"] = "smoke"
    """smoke: 200 steps, 1 seed, 3 demos (a check); reduced: 20k steps, 3 seeds, all demos;
    full: the paper's 100k steps, 3 seeds, all demos."""
    results: str = "results"
    """Where results.csv, provenance.json, the tables and the plots go."""


@dataclass(frozen=True, kw_only=True)
class StorageArgs:
    storage: str | None = None
    """Ray: keep every group's run directory here, where any node resumes it: a folder,
    file://PATH or s3://BUCKET/PREFIX (docs/cluster.md). Default: each node's own, copied back
    to --work when the group ends."""
    storage_options: str | None = None
    """--storage's fsspec options as JSON, e.g. '{"endpoint_url": "http://127.0.0.1:9000"}'
    (S3 also reads AWS_ENDPOINT_URL and the AWS_* credentials)."""

    def storage_spec(self):
        from poil.reproduce.storage import StorageSpec, parse_options

        if self.storage is None:
            if self.storage_options is not None:
                raise ValueError("--storage-options: only with --storage")
            return None
        return StorageSpec(self.storage, parse_options(self.storage_options))


@dataclass(frozen=True)
class ReproduceArgs(StorageArgs, ExperimentArgs):
    """Run one of the paper's experiments as a matrix of cells, resumably (poil.reproduce)."""

    experts: str = "../shared/experts"
    """Folder of the expert policies the data is collected from."""
    work: str = "runs/reproduce"
    """Where the run directories (checkpoints) go."""
    data_root: str | None = None
    """Minari root for the collected data (default: MINARI_DATASETS_PATH or ~/.minari/datasets)."""
    tasks: tuple[str, ...] = ()
    """Only these tasks (default: all of the experiment's)."""
    methods: tuple[str, ...] = ()
    """Only the groups with these methods, as the table names them (e.g. BC 'POIL λ=1'); a
    group trains whole, so POIL λ=1 brings the λ=0 members of its program along."""
    executor: Literal["local", "ray"] = "local"
    """local: groups one after another here; ray: each group a Ray task (pip install poil[ray])."""
    address: str | None = None
    """Ray cluster address (default: start a local instance)."""
    task_cpus: int = 1
    """Ray: CPUs (and JAX CPU devices) per group; one group per CPU uses a machine's cores best
    for groups of few members."""
    task_gpus: float = 0.0
    """Ray: GPUs per group (0.5: two groups share one), on a cluster with GPU nodes
    (pip install poil[cuda12] on them; docs/usage.md, "GPU")."""
    pin: bool = True
    """Ray: pin each group's worker process to --task-cpus cores no other group holds (with
    one XLA thread when that is 1 core)."""
    progress: bool = True
    """Show progress bars."""
    deadline: str | None = None
    """Local executor: start only the groups that the measured time per member-step says will
    finish before this time, an ISO-8601 time (2026-12-19T02:40) or a span from now (2h30m);
    the others are left to a later run (default: no deadline)."""
    resumable: bool = False
    """With --deadline: the work directory outlives this sitting, so the groups that would not
    finish before it start too, after all the ones that would (an interrupted group resumes
    from its checkpoint in a later sitting)."""

    def validate(self) -> None:
        require_int("task_cpus", self.task_cpus, 1)
        if not self.task_gpus >= 0:
            raise ValueError(f"--task-gpus: expected a number >= 0, got {self.task_gpus}")
        if self.task_gpus and self.executor != "ray":
            raise ValueError("--task-gpus: with --executor ray only")
        if self.resumable and self.deadline is None:
            raise ValueError("--resumable: only with --deadline (without one every group starts)")
        if self.deadline is not None:
            from poil.reproduce.deadline import parse_deadline

            parse_deadline(self.deadline)
            if self.executor != "local":
                raise ValueError("--deadline: the local executor only (Ray starts tasks later)")


@dataclass(frozen=True)
class StatusArgs(StorageArgs):
    """Where experiments stand: each group done, started (step, last logged) or queued, and
    the core-hours spent and left. Reads only; safe while `poil reproduce` runs."""

    experiments: Annotated[tuple[str, ...], tyro.conf.Positional]
    """One or more experiments, as `poil reproduce` names them; NAME:SCALE sets one's scale
    (e.g. `table1:full table2:reduced`, a whole queue in one call)."""
    scale: Literal["smoke", "reduced", "full"] = "smoke"
    """The scale of each experiment named without one."""
    results: str = "results"
    """Where the experiments' results stores are."""
    work: str = "runs/reproduce"
    """The run directories `poil reproduce --work` uses."""
    brief: bool = False
    """Only each experiment's line of totals, not its table of groups."""


@dataclass(frozen=True)
class TableArgs(ExperimentArgs):
    """Render an experiment's results store as markdown (paper layout, paper's numbers) + CSV."""

    refresh: bool = False
    """First rebuild the store from the run directories, training nothing: it then holds the
    experiment's finished groups only (rows of cells it no longer has are dropped)."""
    work: str = "runs/reproduce"
    """The run directories `poil reproduce --work` used (read with --refresh)."""


@dataclass(frozen=True)
class CompareArgs:
    """Compare one method with methods of other results stores: IQM [95% CI] of each and
    P(A > B), over the task slices both have (e.g. `poil compare "table1_reading_h1:full:POIL
    λ=0 · H1" table1:full`)."""

    a: Annotated[str, tyro.conf.Positional]
    """The method compared, EXPERIMENT:SCALE:METHOD (the method as its store's table names it)."""
    b: Annotated[tuple[str, ...], tyro.conf.Positional]
    """What it is compared with: EXPERIMENT:SCALE:METHOD, or EXPERIMENT:SCALE for every method
    of that store."""
    metric: Literal["last10_score", "last10_return"] = "last10_score"
    """The per-seed headline compared: normalised score (across tasks) or raw return."""
    results: str = "results"
    """Where the experiments' results stores are."""
    json: bool = False
    """Print the comparisons as JSON instead of a markdown table."""
    plot: str | None = None
    """Also draw the intervals (A's beside each B's) to this path, as PNG and SVG."""


@dataclass(frozen=True)
class PlotArgs(ExperimentArgs):
    """Plot an experiment's results store: learning curves, Figure 2, aggregate intervals."""


def format_summary(summary: dict) -> str:
    """A small markdown table: one row per hyper-parameter setting."""
    source = summary["reference_scores"]["source"]
    lines = [
        f"{summary['algo']} on {summary['task']} ({summary['env_id']}); "
        + (f"scores normalised with {source}" if source else "no reference scores for this task"),
        "",
        "| hparams | seeds | last-10 return | last-10 score | final return | best return |",
        "|---|---|---|---|---|---|",
    ]

    def cell(entry, key):
        v = entry.get(key)
        return "n/a" if v is None else f"{v['mean']:.1f} ± {v['std']:.1f}"

    for g in summary["groups"]:
        hp = ", ".join(f"{k}={v:g}" for k, v in g["hparams"].items())
        diverged = g.get("diverged_seeds") or []
        lines.append(
            f"| {hp} | {len(g['seeds'])} | {cell(g, 'last10_return')} | {cell(g, 'last10_score')} "
            f"| {cell(g, 'final_return')} | {cell(g, 'best_return')} |"
            + (f" diverged: seed(s) {', '.join(map(str, diverged))}" if diverged else "")
        )
    return "\n".join(lines)


def run_train(args: TrainArgs | AlgorithmTrainArgs) -> None:
    from poil.train.run import train

    out = args.out if args.out is not None else str(args.config().default_run_dir())
    summary = train(args.config(), out, resume=args.resume, progress=args.progress,
                    log=args.log)  # fmt: skip
    print(format_summary(summary))
    if args.progress:
        print(f"poil: finished; run directory {out}", file=sys.stderr)


def run_eval(args: EvalArgs) -> None:
    if args.video is not None:
        from poil.evaluate.video import use_offscreen_gl

        use_offscreen_gl()  # before MuJoCo is imported
    from poil.io import json_text
    from poil.policy import evaluate_policies, format_evaluation
    from poil.policy.run_eval import evaluate_run

    deterministic = not args.stochastic
    if args.run is not None:
        out = evaluate_run(Path(args.run), args.episodes, args.eval_seed, args.which,
                           deterministic)  # fmt: skip
    else:
        out = evaluate_policies(args.policy, args.episodes, args.eval_seed, task=args.task,
                                deterministic=deterministic)  # fmt: skip
    print(json_text(out, indent=2) if args.json or "algo" not in out else format_evaluation(out))
    if args.video is not None:
        film(args, out)


def film(args: EvalArgs, out: dict) -> None:
    """One MP4 per member of the evaluation ``out`` into ``args.video``."""
    from poil.evaluate.video import record
    from poil.policy import load_policy
    from poil.tasks import get_task

    task = get_task(out["task"])
    source = args.run if args.run is not None else args.policy
    for i, m in enumerate(out["members"]):
        policy = load_policy(source, i, which=args.which)
        name = "member{}_seed{}{}.mp4".format(
            i, m["seed"], "".join(f"_{k}{v:g}" for k, v in sorted(m["hparams"].items()))
        )
        info = record(policy, task, Path(args.video) / name, args.video_episodes,
                      out["eval_seed"], not args.stochastic)  # fmt: skip
        print(f"{info['file']}: {info['frames']} frames {info['width']}x{info['height']} at "
              f"{info['fps']} fps, returns {[round(r, 1) for r in info['returns']]}")  # fmt: skip


def run_export(args: ExportArgs) -> None:
    from poil.policy import export_policy

    print(export_policy(args.run, args.out, args.member, seed=args.seed, which=args.which))


def run_collect(args: CollectArgs) -> None:
    import poil.policy  # noqa: F401  (registers "poil-policy/1": a trained policy as the expert)
    from poil.data.collect import collect, collect_npz

    how = {
        "episodes": args.episodes,
        "actions": args.actions,
        "seed": args.seed,
        "workers": args.workers,
        "progress": args.progress,
        "overwrite": args.overwrite,
    }
    if args.out.endswith(".npz"):
        print(collect_npz(args.expert, args.task, args.out, **how))
        return
    path = collect(args.expert, args.task, dataset_id=args.out, root=args.root, **how)
    print(path)


def run_bench(args: BenchArgs) -> None:
    from poil.bench import main as bench_main

    bench_main(as_json=args.json, peer=args.peer, members=args.members, experts=args.experts)


def run_expert_train(args: ExpertTrainArgs) -> None:
    from poil.expert.train import train_expert

    rows = train_expert(args.config(), args.out, resume=args.resume, progress=args.progress)
    print(json.dumps(rows[-1] if rows else {}))


def run_expert_export(args: ExpertExportArgs) -> None:
    from poil.expert.train import export_run

    print(export_run(args.run, args.out, args.which))


def _without_deadline(argv: list[str]) -> list[str]:
    """The command as provenance records it: a deadline (and --resumable) decides when groups
    run, not what they give."""
    out, skip = [], False
    for a in argv:
        if skip:
            skip = False
        elif a == "--deadline":
            skip = True
        elif not a.startswith("--deadline=") and a not in ("--resumable", "--no-resumable"):
            out.append(a)
    return out


def run_reproduce(args: ReproduceArgs) -> None:
    from poil.reproduce.deadline import deadline_check, parse_deadline
    from poil.reproduce.plot import SUFFIXES
    from poil.reproduce.runner import reproduce

    fits = None
    if args.deadline is not None:
        at = parse_deadline(args.deadline)
        fits = deadline_check(at, args.experiment, args.scale, args.work, args.results)
    store = reproduce(
        args.experiment,
        args.scale,
        experts=args.experts,
        work=args.work,
        results=args.results,
        data_root=args.data_root,
        only_tasks=tuple(args.tasks),
        only_methods=tuple(args.methods),
        executor=args.executor,
        address=args.address,
        task_cpus=args.task_cpus,
        task_gpus=args.task_gpus,
        pin=args.pin,
        storage=args.storage_spec(),
        progress=args.progress,
        command=" ".join(["poil", *map(shlex.quote, _without_deadline(sys.argv[1:]))]),
        render_each=True,
        fits=fits,
        resumable=args.resumable,
    )
    print(store)  # the table and plots beside it were written with it (render_each)
    print((store.parent / "table.md").read_text())
    for path in sorted(p for p in store.parent.iterdir() if p.suffix in SUFFIXES):
        print(path)


def run_plot(args: PlotArgs) -> None:
    from poil.reproduce.plot import write_plots

    for path in write_plots(args.experiment, args.scale, args.results):
        print(path)


def run_status(args: StatusArgs) -> None:
    from poil.reproduce.experiments import SCALES, get_experiment
    from poil.reproduce.status import (
        estimate_rates,
        experiment_status,
        queue_line,
        render_status,
        scale_statuses,
    )

    if not args.experiments:
        raise ValueError("status: name at least one experiment (e.g. table1 or table1:full)")
    pairs = []
    for name in args.experiments:  # all checked before anything is printed
        experiment, _, scale = name.partition(":")
        scale = scale or args.scale
        if scale not in SCALES:
            raise ValueError(f"scale {scale!r} in {name!r}: expected one of {', '.join(SCALES)}")
        get_experiment(experiment)
        pairs.append((experiment, scale))
    measured: dict[str, list] = {}  # scale -> the groups of every store at that scale
    every_scale = scale_statuses("*", args.work, args.results)
    parts = []
    spec = args.storage_spec()
    storage = None if spec is None else spec.open()
    for i, (experiment, scale) in enumerate(pairs):
        statuses = experiment_status(experiment, scale, args.work, args.results, storage=storage)
        if scale not in measured:
            measured[scale] = scale_statuses(scale, args.work, args.results)
        # Every store measures time per member-step, not only this experiment's.
        rates = estimate_rates(statuses + measured[scale], every_scale)
        parts.append((scale, statuses, rates))
        text = render_status(experiment, scale, statuses, rates)
        if args.brief:
            print(text.splitlines()[0])
        else:
            print(("\n" if i else "") + text, end="")
    if len(pairs) > 1:
        print(("" if args.brief else "\n") + queue_line(parts))


def run_table(args: TableArgs) -> None:
    from poil.reproduce.render import write_table

    if args.refresh:
        from poil.reproduce.runner import refresh_store

        refresh_store(args.experiment, args.scale, args.work, args.results)
    print(write_table(args.experiment, args.scale, args.results).read_text())


def run_compare(args: CompareArgs) -> None:
    from poil.reproduce.compare_stores import compare_lines, compare_stores

    entries = compare_stores(args.a, list(args.b), args.results, args.metric)
    if args.plot is not None:
        from poil.reproduce.plot import comparison_plot

        comparison_plot(entries, Path(args.plot), args.metric)
    if args.json:
        import json

        print(json.dumps(entries, indent=1, ensure_ascii=False))
    else:
        print("\n".join(compare_lines(entries, args.metric)))


ExpertCommands = (
    Annotated[ExpertTrainArgs, tyro.conf.subcommand("train")]
    | Annotated[ExpertExportArgs, tyro.conf.subcommand("export")]
)

Commands = (
    Annotated[TrainArgs, tyro.conf.subcommand("train")]
    | Annotated[EvalArgs, tyro.conf.subcommand("eval")]
    | Annotated[ExportArgs, tyro.conf.subcommand("export")]
    | Annotated[CollectArgs, tyro.conf.subcommand("collect")]
    | Annotated[BenchArgs, tyro.conf.subcommand("bench")]
    | Annotated[ReproduceArgs, tyro.conf.subcommand("reproduce")]
    | Annotated[StatusArgs, tyro.conf.subcommand("status")]
    | Annotated[TableArgs, tyro.conf.subcommand("table")]
    | Annotated[CompareArgs, tyro.conf.subcommand("compare")]
    | Annotated[PlotArgs, tyro.conf.subcommand("plot")]
)


DEBUG_VAR = "POIL_DEBUG"
"""Set to 1 for tyro's full boxed messages and Python tracebacks instead of one-line errors."""


def _parse(argv: list[str]):
    """tyro's parse of ``argv``; its boxed error message, when the arguments do not parse,
    becomes one line (``POIL_DEBUG=1`` keeps the box)."""
    import contextlib
    import io
    import os

    from poil.algos.fields import FIELDS

    def cli():
        if argv[:1] == ["expert"]:
            return tyro.cli(ExpertCommands, args=argv[1:], prog="poil expert")
        if argv[:1] == ["train"] and len(argv) > 1 and argv[1] in FIELDS:
            cls = algorithm_args(argv[1])
            return tyro.cli(cls, args=argv[2:], prog=f"poil train {argv[1]}",
                            description=cls.__doc__)  # fmt: skip
        return tyro.cli(Commands, args=argv, description=__doc__)

    if os.environ.get(DEBUG_VAR):
        return cli()
    captured = io.StringIO()
    try:
        with contextlib.redirect_stderr(captured):
            args = cli()
    except SystemExit as e:
        if e.code in (0, None):
            sys.stderr.write(captured.getvalue())
            raise
        print(f"poil: error: {_one_line(captured.getvalue())}", file=sys.stderr)
        raise SystemExit(2) from None
    sys.stderr.write(captured.getvalue())  # warnings, if any
    return args


def _one_line(boxed: str) -> str:
    """The message inside tyro's box (up to its first rule), as one line."""
    inner = []
    for line in boxed.splitlines()[1:]:
        text = line.strip().strip("│").strip()
        if not text or set(text) <= set("─╰╯"):
            if inner:
                break
            continue
        inner.append(text)
    if inner:
        return " ".join(inner)
    return boxed.strip().splitlines()[-1] if boxed.strip() else "the arguments do not parse"


COMPILING = (RunOutput, EvalArgs, ExportArgs, ReproduceArgs)
"""Commands that compile XLA programs: they get the persistent compilation cache."""


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``poil`` console script. Arguments are parsed before anything heavy
    is imported, so that ``--help`` and argument errors answer at once."""
    argv = sys.argv[1:] if argv is None else list(argv)
    args = _parse(argv)

    from poil.devices import configure_cpu

    configure_cpu()  # before any JAX array exists
    if isinstance(args, COMPILING):
        from poil.compile_cache import enable_compile_cache

        enable_compile_cache()
    from poil.algos import UnknownAlgorithmError
    from poil.data.dataset import DataError
    from poil.reproduce.experiments import UnknownExperimentError
    from poil.tasks import UnknownTaskError
    from poil.train.run_dir import RunExistsError

    handlers = {
        ExpertTrainArgs: run_expert_train,
        ExpertExportArgs: run_expert_export,
        TrainArgs: run_train,
        EvalArgs: run_eval,
        ExportArgs: run_export,
        CollectArgs: run_collect,
        BenchArgs: run_bench,
        ReproduceArgs: run_reproduce,
        StatusArgs: run_status,
        TableArgs: run_table,
        CompareArgs: run_compare,
        PlotArgs: run_plot,
    }
    try:
        if hasattr(args, "validate"):
            args.validate()
        handlers[TrainArgs if isinstance(args, RunOutput) else type(args)](args)
    except (
        DataError,
        UnknownTaskError,
        UnknownAlgorithmError,
        UnknownExperimentError,
        RunExistsError,
        FileNotFoundError,
        ValueError,
    ) as e:
        print(f"poil: error: {e}", file=sys.stderr)
        raise SystemExit(2) from e


if __name__ == "__main__":
    main()
