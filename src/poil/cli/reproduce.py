"""``poil reproduce | status | table | compare | plot``: the paper's experiments, where they
stand, their tables and plots."""

from __future__ import annotations

import dataclasses
import shlex
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import tyro

from poil.validation import require_int


@dataclass(frozen=True)
class ExperimentArgs:
    """What names one experiment's results: the experiment, its scale, the results directory."""

    experiment: Annotated[str, tyro.conf.Positional]
    """The paper's table1, table2, table3, table4 or fig2; beyond it, table1_heads (both policy
    heads), table1_prefs and table1_prefs_reading (the preference-loss family, under R0 and
    the chosen reading), table1_tqc (the TQC experts' data),
    readings (the paper's unstated choices), table1_reading, table3_reading, table4_reading,
    fig2_reading (the chosen reading), table3_negative (its mean negative detached),
    table1_reading_h1, table3_reading_h1 (the first choice, H1), table1_mechanism (H1's
    POIL with its negative's gradient stopped) and table1_init (flax's against PyTorch's
    initialisation of the policy network; docs/reproducing.md)."""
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

    experts: str | None = None
    """Folder of the expert policies the data is collected from (default: $POIL_EXPERTS; only
    needed while a dataset is still to collect)."""
    work: str = "runs/reproduce"
    """Where the run directories (checkpoints) go."""
    data_root: str | None = None
    """Minari root for the collected data (default: MINARI_DATASETS_PATH or ~/.minari/datasets)."""
    tasks: tuple[str, ...] = ()
    """Only these tasks (default: all of the experiment's)."""
    methods: tuple[str, ...] = ()
    """Only the groups with these methods, as the table names them (e.g. BC 'POIL λ=1', or in
    ASCII 'POIL lambda=1', 'BC . H1eps'); a group trains whole, so POIL λ=1 brings the λ=0
    members of its program along."""
    executor: Literal["local", "ray"] = "local"
    """local: groups one after another here; ray: each group a Ray task (pip install poil[ray])."""
    address: str | None = None
    """Ray cluster address (default: start a local instance)."""
    task_cpus: int = 1
    """Ray: CPUs per group (at least the layout's threads: --devices); one group per CPU uses
    a machine's cores best for groups of few members."""
    devices: int | None = None
    """Train each group on N JAX CPU devices over N cores (XLA multi-threaded) instead of the
    store's recorded layout (a new store: one device, one XLA thread per group, the same
    numbers on any machine). Numbers differ between layouts, so a store holds one: another N
    needs another --results."""
    check: str | None = None
    """Rerun one stored group (its run directory's name in provenance.json, e.g. 3f9c0a1b2d4e)
    in a scratch work directory, with the store's layout, and report whether its rows equal
    the store's, row by row; the store is left as it is."""
    task_gpus: float = 0.0
    """Ray: GPUs per group (0.5: two groups share one), on a cluster with GPU nodes
    (pip install poil[cuda12] on them; docs/usage.md, "GPU")."""
    pin: bool = True
    """Ray: pin each group's worker process to cores no other group holds (as many as the
    layout's threads); --no-pin: to its node's first cores."""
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

    def process_layout(self):
        """The layout this process takes: the groups' where it trains them itself (the local
        executor, ``--check``); None for a Ray driver (its tasks are given it)."""
        return self.layout() if self.executor == "local" else None

    def layout(self):
        """The layout the groups train with: ``--devices``, else the store's, else one device
        and one XLA thread; another than the store's is refused (``poil.devices.CpuLayout``)."""
        from poil.devices import ONE_CORE, CpuLayout
        from poil.reproduce.refresh import store_layout
        from poil.reproduce.runner import check_layout

        if self.devices is None:
            return store_layout(self.results, self.experiment, self.scale) or ONE_CORE
        asked = CpuLayout(self.devices, self.devices)
        check_layout(self.results, self.experiment, self.scale, asked)
        return asked

    def validate(self) -> None:
        require_int("task_cpus", self.task_cpus, 1)
        if self.devices is not None:
            require_int("devices", self.devices, 1)
        if self.check is not None and self.executor != "local":
            raise ValueError("--check: with the local executor only")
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
class OnlyTasks:
    """A part of a store to show."""

    tasks: tuple[str, ...] = dataclasses.field(default=(), kw_only=True)
    """Only these tasks (the store's own table.md and plots stay whole: a table is printed, not
    written; plots go to an only-TASKS folder beside them)."""


@dataclass(frozen=True)
class StatusArgs(OnlyTasks, StorageArgs):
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
class TableArgs(OnlyTasks, ExperimentArgs):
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
    λ=0 · H1" table1:full`); or your own runs: `poil compare RUN_DIR RUN_DIR ...`, each against
    the first (its P(> first) and the IQM of each, over the task and data both have)."""

    a: Annotated[str, tyro.conf.Positional]
    """The method compared, EXPERIMENT:SCALE:METHOD (the method as its store's table names it),
    or a run directory (the baseline the others are compared with)."""
    b: Annotated[tuple[str, ...], tyro.conf.Positional]
    """What it is compared with: EXPERIMENT:SCALE:METHOD, or EXPERIMENT:SCALE for every method
    of that store; or run directories."""
    metric: Literal["last10_score", "last10_return"] = "last10_score"
    """The per-seed headline compared: normalised score (across tasks) or raw return."""
    results: str = "results"
    """Where the experiments' results stores are."""
    json: bool = False
    """Print the comparisons as JSON instead of a markdown table."""
    plot: str | None = None
    """Also draw the intervals (A's beside each B's) to this path, as PNG and SVG."""


@dataclass(frozen=True)
class PlotArgs(OnlyTasks, ExperimentArgs):
    """Plot an experiment's results store: learning curves, Figure 2, aggregate intervals; or
    your own runs' learning curves: `poil plot RUN_DIR [RUN_DIR ...] --out FILE`."""

    more_runs: Annotated[tuple[str, ...], tyro.conf.Positional] = ()
    """With run directories: the runs after the first."""
    out: str = "learning_curves.png"
    """With run directories: the figure's file (its suffix the format)."""
    metric: Literal["return", "score"] = "return"
    """With run directories: the curves' value, the mean episode return or normalised score."""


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


def run_reproduce(args: ReproduceArgs, argv: list[str] | None = None) -> None:
    """``argv``: the command's words after ``poil`` (default: this process's), recorded in
    the store's "Made with" line."""
    from poil.reproduce.deadline import deadline_check, parse_deadline
    from poil.reproduce.plot import SUFFIXES
    from poil.reproduce.runner import check_group, reproduce

    if args.check is not None:
        same = check_group(
            args.experiment,
            args.scale,
            args.check,
            experts=args.experts,
            results=args.results,
            data_root=args.data_root,
        )
        raise SystemExit(0 if same else 1)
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
        command=" ".join(
            ["poil", *map(shlex.quote, _without_deadline(sys.argv[1:] if argv is None else argv))]
        ),
        render_each=True,
        fits=fits,
        resumable=args.resumable,
        layout=args.layout(),
    )
    print(store)  # the table and plots beside it were written with it (render_each)
    print((store.parent / "table.md").read_text())
    for path in sorted(p for p in store.parent.iterdir() if p.suffix in SUFFIXES):
        print(path)


def _is_run(path: str) -> bool:
    from poil.training.run_dir import RunDir

    return RunDir(path).record() is not None


def run_plot(args: PlotArgs) -> None:
    if _is_run(args.experiment):
        from poil.api import plot

        print(plot([args.experiment, *args.more_runs], args.out, metric=args.metric))
        return
    if args.more_runs:
        raise ValueError(f"{args.more_runs[0]}: one experiment at a time (or run directories)")
    from poil.reproduce.plot import write_plots

    for path in write_plots(args.experiment, args.scale, args.results, tuple(args.tasks)):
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
    from poil.reproduce.store import store_path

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
    unstarted = 0
    spec = args.storage_spec()
    storage = None if spec is None else spec.open()
    if storage is not None:
        storage.read_probe()
    for i, (experiment, scale) in enumerate(pairs):
        statuses = experiment_status(experiment, scale, args.work, args.results, storage=storage)
        if args.tasks:
            statuses = [s for s in statuses if s.group.cells[0].task in args.tasks]
        if scale not in measured:
            measured[scale] = scale_statuses(scale, args.work, args.results)
        # Every store measures time per member-step, not only this experiment's.
        rates = estimate_rates(statuses + measured[scale], every_scale)
        parts.append((scale, statuses, rates))
        text = render_status(experiment, scale, statuses, rates)
        if not store_path(args.results, experiment, scale).is_file() and storage is None:
            nothing = all(s.state == "queued" for s in statuses)
            first, _, rest = text.partition("\n")
            first += f" No results store {store_path(args.results, experiment, scale)} yet" + (
                f" and no run directory of it in {args.work}." if nothing else "."
            )
            text = first + ("\n" + rest if rest else "")
            unstarted += nothing
        if args.brief:
            print(text.splitlines()[0])
        else:
            print(("\n" if i else "") + text, end="")
    if len(pairs) > 1:
        print(("" if args.brief else "\n") + queue_line(parts))
    if unstarted == len(pairs):
        raise SystemExit(2)  # nothing named has begun: most likely a wrong --results / --work


def run_table(args: TableArgs) -> None:
    from poil.reproduce.render import write_table

    if args.refresh:
        from poil.reproduce.refresh import refresh_store

        refresh_store(args.experiment, args.scale, args.work, args.results)
    else:
        from poil.reproduce.experiments import get_experiment
        from poil.reproduce.store import require_store

        get_experiment(args.experiment)  # an unknown name is said first
        require_store(args.results, args.experiment, args.scale)
    if args.tasks:
        from poil.reproduce.render import render

        print(render(args.experiment, args.scale, args.results, tuple(args.tasks))[0], end="")
        return
    print(write_table(args.experiment, args.scale, args.results).read_text())


def run_compare(args: CompareArgs) -> None:
    if _is_run(args.a):
        _compare_runs(args)
        return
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


def _compare_runs(args: CompareArgs) -> None:
    """``poil compare RUN_DIR ...``: ``poil.compare`` over the runs, the first the baseline."""
    from poil.api import compare
    from poil.api.compare import comparison_lines

    missing = [b for b in args.b if not _is_run(b)]
    if missing:
        raise ValueError(
            f"{missing[0]}: not a run directory: compare runs with runs, or stores with stores"
        )
    metric = "return" if args.metric == "last10_return" else "score"
    table = compare([args.a, *args.b], baseline=Path(args.a), metric=metric)
    if args.json:
        print(table.to_json(orient="records", indent=1))
    else:
        print("\n".join(comparison_lines(table)))
