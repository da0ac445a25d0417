"""The work directory's layout: one ``poil train`` run directory per group,
``<work>/<scale>/<hash of the group's key and grid>`` (a group two experiments share trains
once)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from poil.reproduce.experiments import (
    Group,
)


def group_id(group: Group) -> str:
    """A hash of the group's key and grid: the same for every experiment with this group."""
    identity = json.dumps([group.key, sorted(group.grid.items())], ensure_ascii=True)
    return hashlib.sha256(identity.encode()).hexdigest()[:12]


def group_dir(work: Path, scale: str, group: Group) -> Path:
    """The group's run directory: the same for every experiment with this group."""
    return Path(work) / scale / group_id(group)
