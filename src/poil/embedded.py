"""poil's embedded default: a Hopper-v5 expert that poil trained itself, and 10 of its episodes.

The files live in ``poil/assets/<name>/`` beside a data card (``DATA_CARD.md``, and
``card.json`` with the commands that made each file, the expert's return, seeds, versions and
every file's sha256). ``poil train --dataset embedded:hopper`` reads the demonstrations;
``poil collect --expert embedded:hopper`` rolls the expert out again.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

ASSETS = Path(__file__).parent / "assets"
PREFIX = "embedded:"


def names() -> list[str]:
    return sorted(p.name for p in ASSETS.iterdir() if (p / "card.json").is_file())


def asset_dir(name: str) -> Path:
    directory = ASSETS / name
    if not (directory / "card.json").is_file():
        raise FileNotFoundError(
            f"{PREFIX}{name}: no embedded set of that name (expected one of {names()})"
        )
    return directory


def card(name: str) -> dict[str, Any]:
    return json.loads((asset_dir(name) / "card.json").read_text())


def demos_path(name: str) -> Path:
    return asset_dir(name) / card(name)["files"]["demos"]["path"]


def expert_path(name: str) -> Path:
    return asset_dir(name) / card(name)["files"]["expert"]["path"]


def resolve(spec: str, kind: str) -> str:
    """``embedded:NAME`` -> the path of its ``kind`` ('demos' or 'expert'); other specs as given."""
    if not spec.startswith(PREFIX):
        return spec
    name = spec[len(PREFIX) :]
    return str(demos_path(name) if kind == "demos" else expert_path(name))
