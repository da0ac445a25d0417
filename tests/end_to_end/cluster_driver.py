"""``poil`` with a longer smoke scale, for the kill scenario of
tests/end_to_end/cluster_scenarios.py: its groups run long enough, with a checkpoint at each of
their evaluations, for a node to be killed between two checkpoints; and Table 1 without its third
trajectories (two groups of Hopper BC, one per node). ``python
tests/end_to_end/cluster_driver.py reproduce ...`` as ``poil reproduce``."""

import dataclasses
import sys

from poil.cli import main
from poil.reproduce import experiments as ex

STEPS = 4000
ex.SCALES["smoke"] = ex.Scale("smoke", STEPS, 1, 500, 500, 500, 1, max_demos=3)
table1 = ex.EXPERIMENTS["table1"]
ex.EXPERIMENTS["table1"] = dataclasses.replace(
    table1, cells=tuple(c for c in table1.cells if c.traj in (1, 2))
)

if __name__ == "__main__":
    main(sys.argv[1:])
