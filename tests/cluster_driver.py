"""``poil`` with a longer smoke scale, for the kill scenario of tests/cluster_scenarios.py: its
groups run long enough, with a checkpoint at each of their evaluations, for a node to be killed
between two checkpoints. ``python tests/cluster_driver.py reproduce ...`` as ``poil reproduce``."""

import sys

from poil.cli import main
from poil.reproduce import experiments as ex

ex.SCALES["smoke"] = ex.Scale("smoke", 6000, 1, 500, 500, 500, 1, max_demos=3)

if __name__ == "__main__":
    main(sys.argv[1:])
