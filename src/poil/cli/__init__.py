"""The ``poil`` command: train, eval, export, collect, bench, reproduce, status, table, compare,
plot, claims, beyond, index, readme-table; and ``poil expert train | export`` for experts of
your own (``poil expert --help``); ``poil --version`` prints the version."""

from __future__ import annotations

import os
import sys
import typing
from dataclasses import dataclass
from typing import Annotated

import tyro

from poil.cli.bench import BenchArgs, run_bench
from poil.cli.collect import (
    CollectArgs,
    ExpertExportArgs,
    ExpertTrainArgs,
    run_collect,
    run_expert_export,
    run_expert_train,
)
from poil.cli.data_root import DataRoot
from poil.cli.report import (
    BeyondArgs,
    ClaimsArgs,
    IndexArgs,
    ReadmeTableArgs,
    run_beyond,
    run_claims,
    run_index,
    run_readme_table,
)
from poil.cli.reproduce import (
    CompareArgs,
    PlotArgs,
    ReproduceArgs,
    StatusArgs,
    TableArgs,
    run_compare,
    run_plot,
    run_reproduce,
    run_status,
    run_table,
)
from poil.cli.spelling import normalise, suggestion
from poil.cli.train import (
    INTERRUPTED,
    AlgorithmTrainArgs,
    EvalArgs,
    ExportArgs,
    RunOutput,
    TrainHelp,
    algorithm_args,
    run_eval,
    run_export,
    run_train,
)
from poil.training.config import AlgorithmChoice
from poil.validation import did_you_mean, flag

COMMAND_ARGS: dict[str, type] = {
    "train": TrainHelp,
    "eval": EvalArgs,
    "export": ExportArgs,
    "collect": CollectArgs,
    "bench": BenchArgs,
    "reproduce": ReproduceArgs,
    "status": StatusArgs,
    "table": TableArgs,
    "compare": CompareArgs,
    "plot": PlotArgs,
    "claims": ClaimsArgs,
    "beyond": BeyondArgs,
    "index": IndexArgs,
    "readme-table": ReadmeTableArgs,
}
"""Each command's arguments, by the word that names it."""


@dataclass(frozen=True)
class ExpertHelp:
    """Train an expert of your own (TD3 or SAC) and export it for `poil collect`: `poil expert
    train | export` (`poil expert --help`)."""


ExpertCommands = (
    Annotated[ExpertTrainArgs, tyro.conf.subcommand("train")]
    | Annotated[ExpertExportArgs, tyro.conf.subcommand("export")]
)


Commands = typing.Union[  # noqa: UP007 (built from the table above)
    tuple(Annotated[cls, tyro.conf.subcommand(name)] for name, cls in COMMAND_ARGS.items())
    + (Annotated[ExpertHelp, tyro.conf.subcommand("expert")],)  # listed; `expert` parses apart
]


DEBUG_VAR = "POIL_DEBUG"
"""Set to 1 for tyro's full boxed messages and Python tracebacks instead of one-line errors."""


def _algorithm_first(argv: list[str]) -> list[str]:
    """``poil train NAME ...`` for what means it: ``poil train --algo NAME ...`` (command lines
    written before ``poil train NAME``), and ``poil train --flag ...`` with no name, which
    trains the default algorithm (POIL); ``poil train`` and ``poil train --help`` stay, to list
    the algorithms."""
    if argv[:1] != ["train"]:
        return argv
    rest = list(argv[1:])
    for i, word in enumerate(rest):
        if word == "--algo" and i + 1 < len(rest):
            return ["train", rest[i + 1], *rest[:i], *rest[i + 2 :]]
        if word.startswith("--algo="):
            return ["train", word.split("=", 1)[1], *rest[:i], *rest[i + 1 :]]
    if rest and rest[0].startswith("-") and rest[0] not in ("-h", "--help"):
        return ["train", AlgorithmChoice.algo, *rest]
    return argv


def _parse(argv: list[str]):
    """tyro's parse of ``argv``; its boxed error message, when the arguments do not parse,
    becomes one line (``POIL_DEBUG=1`` keeps the box)."""
    import contextlib
    import io
    import os

    from poil.algos.params import PARAMS

    argv = _algorithm_first(argv)
    algo = argv[1] if argv[:1] == ["train"] and len(argv) > 1 and argv[1] in PARAMS else None
    if algo is not None:
        cls: type | None = algorithm_args(algo)
        declared = PARAMS[algo].declared().items()
        renamed = {flag(p.record): flag(n) for n, p in declared if p.record}
        argv = argv[:2] + normalise(argv[2:], None, cls)
    else:
        cls = COMMAND_ARGS.get(argv[0]) if argv and argv[0] != "expert" else None
        renamed = {}
        argv = normalise(argv, argv[0] if argv else None, cls)
        if argv[:1] == ["train"] and len(argv) > 1 and not argv[1].startswith("-"):
            from poil.algos import unknown_algorithm

            near = did_you_mean(argv[1], PARAMS)
            message = (
                f"no algorithm {argv[1]!r}{near}" if near else unknown_algorithm(argv[1], PARAMS)
            )
            print(f"poil: error: {message}", file=sys.stderr)
            raise SystemExit(2)

    def cli():
        if argv[:1] == ["expert"]:
            return tyro.cli(ExpertCommands, args=argv[1:], prog="poil expert")
        if algo is not None:
            return tyro.cli(cls, args=argv[2:], prog=f"poil train {algo}", description=cls.__doc__)
        return tyro.cli(Commands, args=argv, prog="poil", description=__doc__)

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
        message = _one_line(captured.getvalue())
        words = [*COMMAND_ARGS, "expert"] if len(argv) <= 1 else list(PARAMS)
        hint = suggestion(argv[1:], message, cls, renamed, words)
        print(f"poil: error: {message}" + (f" ({hint})" if hint else ""), file=sys.stderr)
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


READER_GONE = 128 + 13
"""Exit status when the reader of poil's output went away (``poil status | head``): 128 +
SIGPIPE, as the shell reports a command a closed pipe stopped."""


def version() -> str:
    """``poil <version>``: the package's ``__version__``, and the installed distribution's
    version where that differs (an install older than the source tree it points at)."""
    from importlib import metadata

    from poil import __version__

    try:
        installed = metadata.version("poil")
    except metadata.PackageNotFoundError:
        installed = __version__
    return f"poil {__version__}" + (
        f" (installed as {installed})" if installed != __version__ else ""
    )


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``poil`` console script. Arguments are parsed before anything heavy
    is imported, so that ``--help`` and argument errors answer at once."""
    try:
        _main(argv)
    except BrokenPipeError:
        # Quietly, as a Unix tool stops: the rest of the output goes nowhere, also what Python
        # flushes on its way out.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        sys.exit(READER_GONE)
    except KeyboardInterrupt:  # Ctrl-C outside training (which says where it stopped)
        print("poil: interrupted", file=sys.stderr)
        sys.exit(INTERRUPTED)


def _main(argv: list[str] | None) -> None:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv in (["--version"], ["-V"]):
        print(version())
        return
    args = _parse(argv)

    from poil.algos import UnknownAlgorithmError
    from poil.data.dataset import DataError
    from poil.envs.tasks import UnknownTaskError
    from poil.reproduce.experiments import UnknownExperimentError
    from poil.training.run_dir import RunExistsError

    handlers = {
        ExpertTrainArgs: run_expert_train,
        ExpertExportArgs: run_expert_export,
        AlgorithmTrainArgs: lambda a: run_train(a, argv),
        EvalArgs: run_eval,
        ExportArgs: run_export,
        CollectArgs: run_collect,
        BenchArgs: run_bench,
        ReproduceArgs: lambda a: run_reproduce(a, argv),
        StatusArgs: run_status,
        TableArgs: run_table,
        CompareArgs: run_compare,
        PlotArgs: run_plot,
        ClaimsArgs: run_claims,
        BeyondArgs: run_beyond,
        IndexArgs: run_index,
        ReadmeTableArgs: run_readme_table,
    }
    from poil.compile_cache import enable_compile_cache
    from poil.devices import apply_layout, configure_cpu

    try:
        if hasattr(args, "validate"):
            args.validate()
        if isinstance(args, DataRoot):
            args.use_data_root()
        # Before any JAX array exists (the imports above start no backend): the layout a store
        # or a run recorded, else the machine's.
        layout = args.process_layout() if hasattr(args, "process_layout") else None
        if layout is not None:
            apply_layout(layout)
        else:
            configure_cpu()
        if isinstance(args, COMPILING):
            enable_compile_cache()
        handlers[AlgorithmTrainArgs if isinstance(args, RunOutput) else type(args)](args)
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
