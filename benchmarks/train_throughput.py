"""Training throughput of the fused loop for any algorithm and shape (``poil bench`` fixes POIL
at obs 17 / act 6): steps/s per member and aggregate, compile time apart, and the FLOP rate that
makes (XLA's cost analysis of one update times steps/s), to set against the matmul roofline.

    python benchmarks/train_throughput.py --algo iq_learn --obs 11 --act 3 --members 1 3 27

Shapes default to Hopper (obs 11, act 3), batch 256, a 2x256 policy, 1000 random transitions.
The members are split across one CPU device per core, as ``poil train`` does
(``POIL_CPU_DEVICES=1`` for one device; pin with ``taskset`` to measure one core).
"""

from __future__ import annotations

import argparse
import json

from poil.devices import configure_cpu


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--algo", default="poil")
    p.add_argument("--obs", type=int, default=11)
    p.add_argument("--act", type=int, default=3)
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--steps", type=int, default=1000, help="updates per timed chunk")
    p.add_argument("--members", type=int, nargs="+", default=[1, 3, 27])
    a = p.parse_args()
    configure_cpu()  # before JAX starts, as the poil command does
    from poil.bench import step_flops, train_throughput

    shape = {"algo": a.algo, "obs": a.obs, "act": a.act, "batch": a.batch}
    flops = step_flops(**shape)
    for m in a.members:
        out = train_throughput(m, chunk=a.steps, **shape)
        gflops = out["member_steps_per_s"] * flops / 1e9
        print(json.dumps({"algo": a.algo, "step_mflops": flops / 1e6, **out, "gflops": gflops}))


if __name__ == "__main__":
    main()
