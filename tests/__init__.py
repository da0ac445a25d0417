"""poil's tests, in folders that mirror ``src/poil`` (README.md here says what lives where)."""

from pathlib import Path

TESTS = Path(__file__).resolve().parent
"""This folder: the helper scripts some tests run as processes live here."""
ROOT = TESTS.parent
"""The repository: README.md, docs/, results/, scripts/, analysis/ and benchmarks/."""
