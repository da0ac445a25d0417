"""Training throughput of the fused loop for any algorithm and shape (``poil bench`` fixes POIL
at obs 17 / act 6): steps/s per member and aggregate, compile time apart.

    python benchmarks/train_throughput.py --algo poil --obs 11 --act 3 --members 1 3 27

Shapes default to Hopper (obs 11, act 3), batch 256, a 2x256 policy, 1000 expert transitions.
"""

from __future__ import annotations

import argparse
import json

from poil.bench import train_throughput


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--algo", default="poil")
    p.add_argument("--obs", type=int, default=11)
    p.add_argument("--act", type=int, default=3)
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--members", type=int, nargs="+", default=[1, 3, 27])
    a = p.parse_args()
    for m in a.members:
        shape = {"algo": a.algo, "obs": a.obs, "act": a.act, "batch": a.batch}
        print(json.dumps({"algo": a.algo, **train_throughput(m, chunk=a.steps, **shape)}))


if __name__ == "__main__":
    main()
