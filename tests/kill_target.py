"""A process for tests/end_to_end/test_kills.py to kill, and for tests/reproduce/test_layout.py
and test_portable.py to run: `poil reproduce` of a two-group experiment on the embedded Hopper
expert (registered here, as the `tiny` fixture of tests/reproduce/conftest.py does).
``python tests/kill_target.py ARGS`` is ``poil reproduce tiny --scale smoke --no-progress ARGS``."""

from __future__ import annotations

import sys

from poil.cli import main
from poil.reproduce import experiments as ex

if __name__ == "__main__":
    data = ex.DataSpec("mujoco/hopper.npz", "hopper", 1, "mean")
    lam1, lam0 = ex.hp_items(beta=0.2, lam=1.0), ex.hp_items(beta=0.2, lam=0.0)
    cells = (
        ex.Cell("tiny", "BC", "bc", "hopper", data, traj=1),
        ex.Cell("tiny", "POIL λ=1", "poil", "hopper", data, traj=1, hparams=lam1),
        ex.Cell("tiny", "POIL λ=0", "poil", "hopper", data, traj=1, hparams=lam0),
    )
    ex.EXPERIMENTS["tiny"] = ex.Experiment("tiny", "-", "tiny", cells)
    ex.SCALES["smoke"] = ex.Scale("smoke", 120, 2, 20, 20, 20, 1, max_demos=1)
    main(["reproduce", "tiny", "--scale", "smoke", "--no-progress", *sys.argv[1:]])
