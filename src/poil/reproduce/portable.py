"""Provenance that reads the same on any machine: paths under the repository, the home
folder or the experts directory written relative to them."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from poil.reproduce.experiments import (
    SCALES,
)

WORK_ROLE, DATA_ROLE = "<work>", "<data-root>"
"""How provenance names the work directory and the Minari root when they are not inside the
repository: by their role, never by a machine's absolute path."""


def portable_path(path: str) -> str:
    """``path`` as provenance records it: relative to the repository if inside it; a run
    directory (``.../<scale>/<group id>``) under ``<work>``; a collected dataset under
    ``<data-root>``; anything else as given."""
    p = Path(path)
    if not p.is_absolute():
        return path
    try:
        return str(p.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        pass
    parts = p.parts
    if "poil-reproduce" in parts:
        return str(Path(DATA_ROLE, *parts[parts.index("poil-reproduce") :]))
    if len(parts) >= 3 and parts[-2] in SCALES:
        return str(Path(WORK_ROLE, *parts[-2:]))
    return path


EXPERTS_ROLE = "EXPERTS_DIR"
"""How a command names its experts directory: the reader's own (docs/experts.md), wherever the
run's was."""


def portable_command(command: str) -> str:
    """A command anyone can rerun: ``--work`` and ``--data-root`` given as absolute paths are
    dropped (the defaults, or the reader's own), ``--experts`` is named by its role, other
    absolute paths made portable."""
    import shlex

    words, out, i = shlex.split(command), [], 0
    while i < len(words):
        w = words[i]
        if (
            w in ("--work", "--data-root")
            and i + 1 < len(words)
            and Path(words[i + 1]).is_absolute()
        ):
            i += 2
            continue
        if w == "--experts" and i + 1 < len(words):
            out += [w, EXPERTS_ROLE]
            i += 2
            continue
        out.append(portable_path(w) if w.startswith("/") else w)
        i += 1
    return " ".join(shlex.quote(w) for w in out)


def portable_provenance(prov: dict[str, Any]) -> dict[str, Any]:
    """``prov`` with its commands, run directories and datasets made portable (above)."""
    commands = []
    for c in prov.get("commands", []):
        if (c := portable_command(c)) not in commands:
            commands.append(c)
    prov["commands"] = commands
    for entry in prov.get("groups", {}).values():
        for key in ("run_dir", "dataset"):
            if isinstance(entry.get(key), str):
                entry[key] = portable_path(entry[key])
    return prov
