"""poil's Python API (docs/python.md): train, read, compare and plot your own runs.

``poil.train(algo, dataset, ...)`` trains and returns a :class:`Run`; ``poil.load_run(path)``
opens one on disk; ``poil.compare(runs, baseline=...)`` and ``poil.plot(runs)`` put runs side by
side; ``poil.load_dataset`` reads demonstrations. May import training, evaluation, policies and
the report's statistics (``poil.reproduce.aggregate``); the command line imports it, never the
other way round.
"""

from poil.api.compare import compare, plot
from poil.api.run import Run, load_run
from poil.api.train import config, train

__all__ = ["Run", "compare", "config", "load_run", "plot", "train"]
