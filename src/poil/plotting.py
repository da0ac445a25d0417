"""The figure pieces every plot shares: a headless pyplot, a mean line with a std band and
evaluation markers, and atomic saving (a reader never sees half a figure)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np


def pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams["svg.hashsalt"] = "poil"  # fixed SVG ids: the same figure, the same file
    return plt


def band(
    ax: Any,
    steps: Sequence[float],
    mean: Sequence[float],
    std: Sequence[float],
    label: str | None = None,
    alpha: float = 0.2,
    marker_size: float = 3.0,
    color: Any = None,
) -> None:
    """The mean as a line with a marker at each evaluation, and mean +- std as a band."""
    steps, mean, std = (np.asarray(x, dtype=float) for x in (steps, mean, std))
    (line,) = ax.plot(steps, mean, marker="o", ms=marker_size, lw=1.2, label=label, color=color)
    ax.fill_between(steps, mean - std, mean + std, alpha=alpha, color=line.get_color())


def save(fig: Any, path: Path, suffixes: Sequence[str] = (".png",), dpi: int = 120) -> list[Path]:
    """Write ``fig`` to ``path`` with each suffix, atomically, then close it (the same figure
    gives the same bytes)."""
    out = []
    for suffix in suffixes:
        target = Path(path).with_suffix(suffix)
        tmp = target.with_name(f".{target.name}.tmp{suffix}")
        # No creation date in the file, so that re-rendering unchanged results changes nothing.
        fig.savefig(tmp, dpi=dpi, metadata={"Date": None} if suffix in (".svg", ".pdf") else None)
        tmp.replace(target)
        out.append(target)
    pyplot().close(fig)
    return out
