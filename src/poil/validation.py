"""Argument checks shared by every configuration: one line that names the field (as the
command line spells it), what was expected and what was given.

Imported by the configurations themselves (no JAX, no environment), so that a bad argument is
refused before any file or directory is made.
"""

from __future__ import annotations

import contextlib
import contextvars
import math
from collections.abc import Iterable, Iterator
from typing import Any


class ConfigError(ValueError):
    """A bad argument or option value."""


_PYTHON_SPELLING = contextvars.ContextVar("poil_python_spelling", default=False)


def flag(name: str) -> str:
    """A field as the caller spells it: ``--bc-weight`` on the command line, ``bc_weight=``
    inside :func:`python_spelling` (the Python API)."""
    return f"{name}=" if _PYTHON_SPELLING.get() else "--" + name.replace("_", "-")


def setting(name: str, value: str) -> str:
    """A field given a value, as the caller writes it: ``--tanh-eps 0.01`` or
    ``tanh_eps=0.01``."""
    return f"{flag(name)}{value}" if _PYTHON_SPELLING.get() else f"{flag(name)} {value}"


@contextlib.contextmanager
def python_spelling() -> Iterator[None]:
    """Messages name fields as keyword arguments (``bc_weight=``) while this is active."""
    token = _PYTHON_SPELLING.set(True)
    try:
        yield
    finally:
        _PYTHON_SPELLING.reset(token)


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the choice nearest ``word``, or nothing when none is near."""
    import difflib

    near = difflib.get_close_matches(word, list(choices), 1, cutoff=0.6)
    return f" (did you mean {near[0]!r}?)" if near else ""


def _fail(name: str, expected: str, value: Any) -> None:
    raise ConfigError(f"{flag(name)}: expected {expected}, got {value!r}")


def require_int(name: str, value: Any, low: int, *, optional: bool = False) -> None:
    """An integer (not a bool) of at least ``low``; None too when ``optional``."""
    if value is None and optional:
        return
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        _fail(name, f"an integer >= {low}", value)


def _interval(low: float | None, high: float | None, low_open: bool, high_open: bool) -> str:
    if low is not None and high is not None:
        return f"a number in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
    if low is not None:
        return f"a finite number {'>' if low_open else '>='} {low:g}"
    if high is not None:
        return f"a finite number {'<' if high_open else '<='} {high:g}"
    return "a finite number"


def require_float(
    name: str,
    value: Any,
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
    high_open: bool = False,
    optional: bool = False,
) -> None:
    """A finite number within the bounds (open or closed); None too when ``optional``."""
    if value is None and optional:
        return
    expected = _interval(low, high, low_open, high_open)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        _fail(name, expected, value)
    if low is not None and (value <= low if low_open else value < low):
        _fail(name, expected, value)
    if high is not None and (value >= high if high_open else value > high):
        _fail(name, expected, value)


def require_floats(
    name: str, values: Iterable[Any] | None, low: float, *, low_open: bool = False
) -> None:
    """None (the default), or a non-empty sequence of finite numbers above ``low``."""
    if values is None:
        return
    values = tuple(values)
    if not values:
        _fail(name, "one value or more", values)
    for v in values:
        require_float(name, v, low, low_open=low_open)


def require_choice(name: str, value: Any, choices: tuple, *, optional: bool = False) -> None:
    if value is None and optional:
        return
    if value not in choices:
        _fail(name, "one of " + ", ".join(repr(c) for c in choices), value)


def require_bool(name: str, value: Any, *, optional: bool = False) -> None:
    if value is None and optional:
        return
    if not isinstance(value, bool):
        _fail(name, "True or False", value)


def require_widths(name: str, widths: Any) -> None:
    """One layer width or more, each an integer >= 1."""
    if not widths:
        raise ConfigError(f"{flag(name)}: expected one width or more, got ()")
    for width in widths:
        require_int(name, width, 1)
