"""What the command line forgives and what it suggests, before and after tyro parses: booleans
in any case (``--sigmoid false``), a run given either way (``poil eval RUN`` or ``--run RUN``,
``poil export RUN`` or ``--run RUN``), and a "did you mean" for a flag, an algorithm or a
command that is not there (``--lam`` on ``poil train poil`` is ``--bc-weight``)."""

from __future__ import annotations

import dataclasses
import difflib
import re
import typing
from typing import Any

from poil.validation import flag

RUN_TAKING = ("eval", "export")
"""Commands whose run directory (or policy file) may come as the first word or as ``--run``."""
_BOOL_WORDS = {"true": "True", "false": "False", "none": "None"}


def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls, include_extras=True)


def _plain(tp: Any) -> Any:
    """``tp`` without ``Annotated``."""
    while typing.get_origin(tp) is typing.Annotated:
        tp = typing.get_args(tp)[0]
    return tp


def flags_of(cls: type) -> dict[str, str]:
    """Every flag of the arguments dataclass ``cls`` -> its field (``--no-x`` for a bool)."""
    out = {}
    for f in dataclasses.fields(cls):
        out[flag(f.name)] = f.name
        if _plain(_hints(cls)[f.name]) is bool:
            out["--no-" + f.name.replace("_", "-")] = f.name
    return out


def normalise(argv: list[str], command: str | None, cls: type | None) -> list[str]:
    """``argv`` as tyro reads it: ``--x false`` for a bool field (``--no-x``) or an optional
    bool (``--x False``), and the run of ``eval`` / ``export`` moved to where each takes it."""
    argv = list(argv)
    if cls is not None:
        hints = _hints(cls)
        fields = {flag(f.name): f.name for f in dataclasses.fields(cls)}
        out: list[str] = []
        i = 0
        while i < len(argv):
            word, value = argv[i], (argv[i + 1] if i + 1 < len(argv) else "").lower()
            kind = _plain(hints[fields[word]]) if word in fields else None
            if kind is bool and value in ("true", "false"):
                out.append(word if value == "true" else "--no-" + word[2:])
                i += 2
            elif kind == bool | None and value in _BOOL_WORDS:
                out += [word, _BOOL_WORDS[value]]
                i += 2
            else:
                out.append(word)
                i += 1
        argv = out
    if command == "eval" and len(argv) > 1 and not argv[1].startswith("-"):
        argv[1:2] = ["--policy" if argv[1].endswith(".npz") else "--run", argv[1]]
    if command == "export" and "--run" in argv[1:-1]:
        at = argv.index("--run", 1)
        argv[1:] = [argv[at + 1], *argv[1:at], *argv[at + 2 :]]
    return argv


def suggestion(
    argv: list[str], message: str, cls: type | None, renamed: dict[str, str], words: list[str]
) -> str | None:
    """A hint for tyro's ``message`` about ``argv``: the flag an unknown one was meant to be
    (``renamed``: a shared field name -> this command's flag, else the nearest flag of ``cls``),
    or the command / algorithm an unknown word was meant to be (nearest of ``words``)."""
    if "nrecognized" not in message:
        return None
    unknown = [w for w in argv if w.startswith("--") and (cls is None or w not in flags_of(cls))]
    hints = []
    for word in unknown:
        name = word.split("=", 1)[0]
        if name in renamed:
            hints.append(f"{name} is {renamed[name]} here")
        elif cls is not None and (near := difflib.get_close_matches(name, flags_of(cls), 1)):
            hints.append(f"did you mean {near[0]}?")
    if not unknown:
        for word in re.findall(r"[\w./-]+", message.split(":", 1)[-1]):
            if near := difflib.get_close_matches(word, words, 1, cutoff=0.6):
                hints.append(f"did you mean {near[0]!r}?")
                break
    return "; ".join(hints) or None
