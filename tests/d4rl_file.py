"""An ``ExpertDataset`` written as a D4RL-layout HDF5 file (``observations``, ``actions``,
``next_observations``, ``rewards``, ``terminals``, ``timeouts``): the file a researcher brings."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from poil.data.dataset import ExpertDataset


def write_d4rl(data: ExpertDataset, path: str | Path) -> Path:
    """``data`` in D4RL's layout at ``path``; an episode cut short by its time limit (or by the
    end of the data) is a timeout."""
    import h5py

    ends = np.append(data.episode_starts[1:], data.num_transitions) - 1
    timeouts = data.truncations.copy()
    timeouts[ends] |= ~data.terminations[ends]
    with h5py.File(path, "w") as f:
        f["observations"] = data.observations
        f["actions"] = data.actions
        f["next_observations"] = data.next_observations
        f["rewards"] = data.rewards
        f["terminals"] = data.terminations
        f["timeouts"] = timeouts
    return Path(path)
