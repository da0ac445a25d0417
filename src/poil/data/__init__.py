"""Expert data: validated datasets, their readers and writers, expert policies and collection.

``collect`` is imported from :mod:`poil.data.collect` directly (it pulls in minari and tqdm).
"""

from poil.data.dataset import DataError, ExpertDataset, validate_arrays
from poil.data.expert_files import load_expert
from poil.data.expert_policy import ExpertPolicy
from poil.data.loaders import (
    load_d4rl_hdf5,
    load_dataset,
    load_minari,
    load_npz,
    minari_dataset_dir,
    minari_root,
    save_npz,
)

__all__ = [
    "DataError",
    "ExpertDataset",
    "ExpertPolicy",
    "load_d4rl_hdf5",
    "load_dataset",
    "load_expert",
    "load_minari",
    "load_npz",
    "minari_dataset_dir",
    "minari_root",
    "save_npz",
    "validate_arrays",
]
