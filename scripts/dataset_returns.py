"""What return do the demonstrations themselves have?

Prints, for a dataset (anything ``poil train --dataset`` reads) and each selection asked for
(``--demos N``: its first N episodes, as ``poil train --demos``; ``--traj K``: episode K), the
episodes' mean ± std return, their median and length, so a policy's score can be read against
the data it imitates.

    python scripts/dataset_returns.py DATASET [--demos 100 5000] [--traj 1 2 3]
"""

from __future__ import annotations

import argparse

import numpy as np

from poil.data.dataset import DataError, ExpertDataset
from poil.data.loaders import load_dataset


def summary(label: str, data: ExpertDataset) -> str:
    r = data.episode_returns()
    return (f"{label}: {len(r)} episodes, return {r.mean():.1f} ± {r.std():.1f} (median "
            f"{np.median(r):.1f}), length {data.episode_lengths.mean():.1f}")  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("dataset")
    p.add_argument("--demos", type=int, nargs="*", default=[])
    p.add_argument("--traj", type=int, nargs="*", default=[])
    a = p.parse_args()
    try:
        data = load_dataset(a.dataset)
        lines = [summary("all", data)]
        lines += [summary(f"demos {n}", data.select(demos=n)) for n in a.demos]
        lines += [summary(f"traj {k}", data.select(traj=k)) for k in a.traj]
    except DataError as e:
        p.error(str(e))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
