"""Print poil's import graph between its top-level modules and subpackages: one line per
module, the others it imports (``import-linter``'s grimp, which ``make test`` runs as
``lint-imports``). Usage: ``python scripts/import_graph.py``."""

from __future__ import annotations

from collections import defaultdict

import grimp


def top(module: str) -> str:
    """``poil.data.collect`` -> ``poil.data``; ``poil.cli`` stays."""
    return ".".join(module.split(".")[:2])


def main() -> None:
    graph = grimp.build_graph("poil")
    edges: dict[str, set[str]] = defaultdict(set)
    for module in graph.modules:
        for imported in graph.find_modules_directly_imported_by(module):
            if imported.startswith("poil") and top(imported) != top(module):
                edges[top(module)].add(top(imported).removeprefix("poil."))
    for module in sorted(edges):
        print(module, "->", ", ".join(sorted(edges[module])))


if __name__ == "__main__":
    main()
