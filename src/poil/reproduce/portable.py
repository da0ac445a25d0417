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
FOLDER_ROLES = {
    "--experts": EXPERTS_ROLE,
    "--work": "WORK_DIR",
    "--data-root": "DATA_ROOT",
    "--results": "RESULTS_DIR",
}
"""How a command names a folder given outside the repository: by its role, for the reader to
put their own in (a folder inside the repository stays as its relative path; the experts
directory is always named by its role)."""


def portable_command(command: str) -> str:
    """A command anyone can rerun as printed once they put their own folders in: every flag
    that says where data and runs live is kept, relative to the repository when inside it,
    else named by its role (:data:`FOLDER_ROLES`); other absolute paths made portable."""
    import shlex

    words, out, i = shlex.split(command), [], 0
    while i < len(words):
        w = words[i]
        flag, _, attached = w.partition("=")
        if flag in FOLDER_ROLES and (attached or i + 1 < len(words)):
            value = attached or words[i + 1]
            inside = portable_path(value) if Path(value).is_absolute() else value
            keep = flag != "--experts" and not Path(inside).is_absolute()
            keep = keep and not inside.startswith(("<", ".."))
            out += [flag, inside if keep else FOLDER_ROLES[flag]]
            i += 1 if attached else 2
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
