"""``--data-root``: the one name of the Minari root on every command that reads or writes
datasets (``MINARI_DATASETS_PATH`` when it is not given, else ``~/.minari/datasets``)."""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from typing import Annotated

import tyro

MINARI_ROOT_ENV = "MINARI_DATASETS_PATH"


@dataclass(frozen=True)
class DataRoot:
    """Where Minari datasets are read and written."""

    data_root: Annotated[str | None, tyro.conf.arg(aliases=("--root",))] = dataclasses.field(
        default=None, kw_only=True
    )
    """Minari root of the datasets named by id (default: MINARI_DATASETS_PATH, else
    ~/.minari/datasets)."""

    def use_data_root(self) -> None:
        """Make ``--data-root`` the root this process reads Minari ids from (as
        ``MINARI_DATASETS_PATH`` would), before any dataset is read."""
        if self.data_root is not None:
            os.environ[MINARI_ROOT_ENV] = str(self.data_root)
