"""Shared fixtures. Tests build their own tiny data: nothing from ../shared, no downloads."""

from __future__ import annotations

from pathlib import Path

import pytest

from poil.devices import configure_cpu

# Two CPU devices whatever the machine, so every training test also runs the member split.
configure_cpu(2)


@pytest.fixture
def minari_root(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An empty local Minari root, set as $MINARI_DATASETS_PATH for the test."""
    root = tmp_path / "minari"
    root.mkdir()
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return root
