"""The fenced code blocks of README.md and docs/*.md, and the shell commands a bash block holds:
what tests/end_to_end/test_documented_examples.py runs."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

LANGUAGES = {"bash": "bash", "sh": "bash", "shell": "bash", "python": "python", "py": "python"}
"""A fence's language, as the test runs it: the blocks of these languages are code."""

_FENCE = re.compile(r"^(?P<indent> *)(?P<fence>`{3,}|~{3,})\s*(?P<info>[^`\s]*)")
_OPTIONAL = re.compile(r"(?<=\s)\[(-[^\[\]]*)\]")
"""An optional part as the docs write it: ``[--data-root DIR]``, a word that starts a flag."""


@dataclass(frozen=True)
class Block:
    """One fenced block: the file (from the repository's root), the line of its opening fence
    (1-based), its language (the info string's first word, "" where none) and its text."""

    file: str
    line: int
    lang: str
    text: str

    @property
    def where(self) -> str:
        return f"{self.file}:{self.line}"

    @property
    def head(self) -> str:
        """The first line that is neither blank nor a comment (what the registry keys on)."""
        for line in self.text.splitlines():
            if line.strip() and not line.lstrip().startswith("#"):
                return line.strip()
        return ""

    @property
    def kind(self) -> str | None:
        """ "bash" or "python" for a code block, None for anything else (output, a layout)."""
        return LANGUAGES.get(self.lang.lower())


def fenced_blocks(text: str, file: str) -> list[Block]:
    """Every fenced block of markdown ``text`` (backtick or tilde fences, indented or not); a
    block whose fence is never closed runs to the end, as markdown reads it."""
    found, lines, i = [], text.splitlines(), 0
    while i < len(lines):
        opening = _FENCE.match(lines[i])
        if not opening:
            i += 1
            continue
        indent, fence = len(opening["indent"]), opening["fence"]
        closing = re.compile(rf"^ *{fence[0]}{{{len(fence)},}}\s*$")
        body, j = [], i + 1
        while j < len(lines) and not closing.match(lines[j]):
            line = lines[j]
            body.append(line[min(indent, len(line) - len(line.lstrip(" "))) :])
            j += 1
        found.append(Block(file, i + 1, opening["info"], "\n".join(body) + "\n"))
        i = j + 1
    return found


def documented_blocks(root: Path) -> list[Block]:
    """The blocks of ``root``'s README.md and of every docs/*.md, in that order."""
    files = [root / "README.md", *sorted((root / "docs").glob("*.md"))]
    return [
        block
        for path in files
        for block in fenced_blocks(path.read_text(), path.relative_to(root).as_posix())
    ]


def commands(text: str) -> list[str]:
    """A bash block's commands: lines joined over a trailing backslash, blank lines and lines
    holding only a comment left out (a comment after a command stays: bash reads it)."""
    out, pending = [], ""
    for line in text.splitlines():
        if not pending and (not line.strip() or line.lstrip().startswith("#")):
            continue
        if line.rstrip().endswith("\\"):
            pending += line.rstrip()[:-1].rstrip() + " "
            continue
        out.append((pending + line.strip()) if pending else line.strip())
        pending = ""
    if pending:
        out.append(pending.strip())
    return out


def resolve_optional(command: str, keep: bool) -> str:
    """``command`` with each optional part written out (``keep``) or left out."""
    return _OPTIONAL.sub(lambda m: m[1] if keep else "", command)
