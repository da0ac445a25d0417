"""What return do the demonstrations themselves have?

Prints, for a dataset (anything ``poil train --dataset`` reads) and each selection asked for
(``--demos N``: its first N episodes, as ``poil train --demos``; ``--traj K``: episode K), the
episodes' mean ± std return, their median and length, so a policy's score can be read against
the data it imitates.

    python analysis/dataset_returns.py DATASET [--demos 100 5000] [--traj 1 2 3] [--below 1000]
"""

from __future__ import annotations

import argparse

import numpy as np

from poil.data.dataset import DataError, ExpertDataset
from poil.data.loaders import load_dataset


def summary(label: str, data: ExpertDataset, below: float | None = None) -> str:
    """One line: the episodes' return, median and length, the share that end before the
    longest; with ``below``, the share returning less (those that run the full length apart)
    and the mean of the rest."""
    r, length = data.episode_returns(), data.episode_lengths
    short = length < length.max()
    line = (
        f"{label}: {len(r)} episodes, return {r.mean():.1f} ± {r.std():.1f} (median "
        f"{np.median(r):.1f}), length {length.mean():.1f} ({100 * short.mean():.1f}% end "
        f"before {length.max()} steps)"
    )
    if below is not None:
        low = r < below
        rest = f"{r[~low].mean():.1f}" if (~low).any() else "none"
        line += (
            f"; return < {below:g}: {100 * low.mean():.1f}% ({100 * (low & ~short).mean():.1f}"
            f"% running the full {length.max()} steps), the rest {rest}"
        )
    return line


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("dataset")
    p.add_argument("--demos", type=int, nargs="*", default=[])
    p.add_argument("--traj", type=int, nargs="*", default=[])
    p.add_argument("--below", type=float, help="also the share of episodes returning less")
    a = p.parse_args()
    try:
        data = load_dataset(a.dataset)
        lines = [summary("all", data, a.below)]
        lines += [summary(f"demos {n}", data.select(demos=n), a.below) for n in a.demos]
        lines += [summary(f"traj {k}", data.select(traj=k), a.below) for k in a.traj]
    except DataError as e:
        p.error(str(e))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
