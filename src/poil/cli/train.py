"""``poil train | eval | export``: their arguments, what they run, and the summary table
a finished run prints."""

from __future__ import annotations

import dataclasses
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import tyro

from poil.algos.params import PARAMS
from poil.cli.data_root import DataRoot
from poil.cli.task_flag import RawEnv, task_name
from poil.evaluate.video import VIDEO_SIZE
from poil.training.config import RunSettings, TrainConfig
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
    """Continue an interrupted run in --out from its last checkpoint; with a larger --steps,
    extend a run (finished or not) to that many steps."""
    progress: bool = True
    """Show a progress bar."""
    log: Literal["none", "tensorboard", "wandb"] = "none"
    """Also send the scalars (the metrics file is always written) to TensorBoard event files in the
    run directory, or to Weights & Biases (offline unless WANDB_MODE=online)."""
    reading: str | None = None
    """Train under a reading of what the paper leaves unstated (docs/usage.md, "Readings"): R0,
    H1, H1′, H1ε (the reading nearest the paper), H1ε0.01 or H5. The run records the
    fields it sets (head, clamp, negative, learning rate), not its name."""

    def process_layout(self):
        """With --resume: the layout the run recorded (``poil.devices.CpuLayout``), so that it
        goes on with the same numbers on another machine; else None (the machine's)."""
        from poil.training.run_dir import RunDir

        if not self.resume:
            return None
        out = self.out if self.out is not None else self.config().default_run_dir()  # type: ignore[attr-defined]
        record = RunDir(out).record()
        if not record or not record.get("layout"):
            return None
        from poil.devices import CpuLayout

        return CpuLayout.from_json(record["layout"])


@dataclass(frozen=True)
class RequiredDataset:
    """``--dataset`` shown as required in ``--help`` (``TrainConfig`` needs a default)."""

    dataset: Annotated[str, tyro.conf.arg(help_behavior_hint="(required)")] = ""


ALGORITHM_NAMES = ", ".join(PARAMS)


@dataclass(frozen=True)
class TrainHelp:
    __doc__ = (
        "Train an algorithm on expert demonstrations: `poil train NAME --dataset ...`; seeds x "
        f"hyper-parameters train as one program (NAME: {ALGORITHM_NAMES}; `poil train NAME "
        "--help` shows its fields, names and defaults)."
    )

    def validate(self) -> None:
        raise ConfigError(f"poil train NAME: expected an algorithm ({ALGORITHM_NAMES})")


@dataclass(frozen=True)
class AlgorithmTrainArgs(RequiredDataset, RunOutput, DataRoot, RawEnv, RunSettings):
    """``poil train NAME``: the run's settings plus one algorithm's own fields (added by
    :func:`algorithm_args`)."""

    def config(self) -> TrainConfig:
        cls = PARAMS[self.algo]  # type: ignore[attr-defined]
        own = {}
        for name, p in cls.declared().items():
            value = getattr(self, name)
            # The default stays unset: one run directory whether or not it is spelled out.
            own[name] = None if value == ((p.default,) if p.traced else p.default) else value
        settings = {**fields_of(self, RunSettings), "task": task_name(self.task, self.raw_env)}
        cfg = TrainConfig(algo=self.algo, **settings, params=cls(**own))  # type: ignore[attr-defined]
        from poil.api.readings import with_reading

        return with_reading(cfg, self.reading)

    def validate(self) -> None:
        self.config().validate()


def algorithm_args(name: str) -> type[AlgorithmTrainArgs]:
    """The arguments of ``poil train NAME``: :class:`AlgorithmTrainArgs` with the algorithm's
    hyper-parameters (several values each: members of one program) and options."""
    own = [
        (
            field_name,
            Annotated[tuple[float, ...] if p.traced else p.kind, tyro.conf.arg(help=p.help)],
            dataclasses.field(default=(p.default,) if p.traced else p.default),
        )
        for field_name, p in PARAMS[name].declared().items()
    ]
    doc = f"Train {name} on expert demonstrations; seeds x hyper-parameters train as one program."
    return dataclasses.make_dataclass(
        f"Train_{name}",
        own,
        bases=(AlgorithmTrainArgs,),
        frozen=True,
        namespace={"algo": name, "__doc__": doc},
    )


@dataclass(frozen=True)
class EvalArgs(DataRoot):
    """Evaluate a run directory's policies, or an exported policy file, and print a table (no
    dataset needed)."""

    run: str | None = None
    """Run directory written by `poil train` (every member)."""
    policy: str | None = None
    """A poil-policy/1 file (`poil export`, `poil expert export`), instead of --run."""
    task: str | None = None
    """The task to evaluate on (default: the one the policy was trained on)."""
    raw_env: bool = False
    """Keep a gymnasium id given to --task as gymnasium registers it instead of the poil task
    it is the environment of (see `poil train --help`)."""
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
    video_size: tuple[int, int] = VIDEO_SIZE
    """Width and height of the video's frames (larger frames render more slowly: docs/usage.md
    has the frame rates)."""

    def validate(self) -> None:
        require_int("video_episodes", self.video_episodes, 1)
        for side in self.video_size:
            require_int("video_size", side, 16)
        if self.video is not None:
            from poil.evaluate.video import check_video

            check_video()
        if (self.run is None) == (self.policy is None):
            raise ConfigError("eval: expected one of --run RUN or --policy FILE")
        if self.run is not None and self.task is not None:
            raise ConfigError("--task: only with --policy (a run evaluates on its own task)")
        if self.raw_env and self.task is None:
            raise ConfigError("--raw-env: only with --task (the gymnasium id to keep)")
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


def format_summary(summary: dict) -> str:
    """A small markdown table: one row per hyper-parameter setting, under the algorithm's own
    names; the first line says what else sets the run apart (its head, clamp, negative)."""
    from poil.training.config import hparams_label

    source = summary["reference_scores"]["source"]
    setting = summary.get("setting")
    k = summary["members"][0]["last_k"] if summary["members"] else 0
    last = f"last-{k}"
    lines = [
        f"{summary['algo']} on {summary['task']} ({summary['env_id']})"
        + (f", {setting}" if setting else "")
        + "; "
        + (f"scores normalised with {source}" if source else "no reference scores for this task"),
        "",
        f"| hparams | seeds | {last} return | {last} score | final return | best return |",
        "|---|---|---|---|---|---|",
    ]

    def cell(entry, key):
        v = entry.get(key)
        return "n/a" if v is None else f"{v['mean']:.1f} ± {v['std']:.1f}"

    for g in summary["groups"]:
        hp = hparams_label(summary["algo"], g["hparams"])
        diverged = g.get("diverged_seeds") or []
        lines.append(
            f"| {hp} | {len(g['seeds'])} | {cell(g, 'last_k_return')} | {cell(g, 'last_k_score')} "
            f"| {cell(g, 'final_return')} | {cell(g, 'best_return')} |"
            + (f" diverged: seed(s) {', '.join(map(str, diverged))}" if diverged else "")
        )
    lines += [
        "",
        f"(mean ± std over seeds, std with ddof=0; {last}: the mean of the last {k} evaluations)",
        *(f"warning: {w}" for w in summary.get("warnings", [])),
    ]
    return "\n".join(lines)


def run_train(args: AlgorithmTrainArgs, argv: list[str] | None = None) -> None:
    """``poil train``; ``argv``: its command line (after ``poil``), for the command that
    resumes it after Ctrl-C."""
    from poil.training.run import TrainingInterrupted, train
    from poil.training.run_dir import RunDir

    task_name(args.task, args.raw_env, announce=True)
    cfg = args.config()
    out = args.out if args.out is not None else str(cfg.default_run_dir())
    run = RunDir(out)
    finished = run.is_finished() and (run.record() or {})["config"]["steps"] == cfg.steps
    try:
        summary = train(cfg, out, resume=args.resume, progress=args.progress, log=args.log)
    except TrainingInterrupted as e:
        print(f"poil: {e.args[0]}: `{resume_command(argv, out)}` continues", file=sys.stderr)
        raise SystemExit(INTERRUPTED) from None
    if finished:
        print(
            f"poil: {out} already finished at step {cfg.steps}: nothing trained "
            "(--out another folder to train again, or a larger --steps with --resume to go "
            "on); its summary:",
            file=sys.stderr,
        )
    print(format_summary(summary))
    if args.progress:
        print(f"poil: finished; run directory {out}", file=sys.stderr)


INTERRUPTED = 128 + 2
"""Exit status of a command stopped by Ctrl-C: 128 + SIGINT, as the shell reports it."""


def resume_command(argv: list[str] | None, out: str) -> str:
    """The command line that continues an interrupted ``poil train ARGV``: the same arguments
    with ``--resume`` (and ``--out``, when they left it to the default)."""
    import shlex

    if argv is None:
        return shlex.join(["poil", "train", "...", "--out", out, "--resume"])
    words = [w for w in argv if w not in ("--resume", "--no-resume")]
    if not any(w == "--out" or w.startswith("--out=") for w in words):
        words += ["--out", out]
    return shlex.join(["poil", *words, "--resume"])


def run_eval(args: EvalArgs) -> None:
    if args.video is not None:
        from poil.evaluate.video import use_offscreen_gl

        use_offscreen_gl()  # before MuJoCo is imported
    from poil.io import json_text
    from poil.policy import evaluate_policies, format_evaluation
    from poil.policy.run_eval import evaluate_run

    deterministic = not args.stochastic
    if args.run is not None:
        out = evaluate_run(Path(args.run), args.episodes, args.eval_seed, args.which, deterministic)
    else:
        task = None if args.task is None else task_name(args.task, args.raw_env, announce=True)
        out = evaluate_policies(
            args.policy, args.episodes, args.eval_seed, task=task, deterministic=deterministic
        )
    print(json_text(out, indent=2) if args.json or "algo" not in out else format_evaluation(out))
    if args.video is not None:
        film(args, out)


def film(args: EvalArgs, out: dict) -> None:
    """One MP4 per member of the evaluation ``out`` into ``args.video``."""
    from poil.envs.tasks import get_task
    from poil.evaluate.video import record
    from poil.policy import load_policy

    task = get_task(out["task"])
    source = args.run if args.run is not None else args.policy
    for i, m in enumerate(out["members"]):
        policy = load_policy(source, i, which=args.which)
        name = "member{}_seed{}{}.mp4".format(
            i, m["seed"], "".join(f"_{k}{v:g}" for k, v in sorted(m["hparams"].items()))
        )
        info = record(
            policy,
            task,
            Path(args.video) / name,
            args.video_episodes,
            out["eval_seed"],
            not args.stochastic,
            size=args.video_size,
            progress=True,
        )
        print(
            f"{info['file']}: {info['frames']} frames {info['width']}x{info['height']} at "
            f"{info['fps']} fps, returns {[round(r, 1) for r in info['returns']]}"
        )


def run_export(args: ExportArgs) -> None:
    from poil.policy import export_policy

    print(export_policy(args.run, args.out, args.member, seed=args.seed, which=args.which))
