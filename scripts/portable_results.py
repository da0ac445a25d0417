"""Rewrite every results store's provenance with portable paths (``poil.reproduce.runner.
portable_provenance``) and render its table again; results.csv is not touched.

    python scripts/portable_results.py [results]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from poil.io import atomic_write_text
from poil.reproduce.experiments import EXPERIMENTS
from poil.reproduce.portable import portable_provenance
from poil.reproduce.render import write_table


def main(results: Path) -> None:
    for prov_path in sorted(results.glob("*/*/provenance.json")):
        experiment, scale = prov_path.parent.parent.name, prov_path.parent.name
        prov = portable_provenance(json.loads(prov_path.read_text()))
        atomic_write_text(prov_path, json.dumps(prov, indent=2))
        if experiment in EXPERIMENTS:
            write_table(experiment, scale, results)
        print(prov_path)


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "results"))
