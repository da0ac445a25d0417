"""``poil bench``: its arguments and what it runs."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class BenchArgs:
    """Measure training, evaluation, collection and start-up on this machine (see poil.bench)."""

    json: bool = False
    """Print one JSON object instead of one line per figure."""
    peer: tuple[str, ...] = ()
    """PyTorch peer scripts to measure against: peer_torch_poil.py (eager, one member) and/or
    peer_torch_vmap.py (torch.func.vmap ensemble); none given, none measured."""
    members: tuple[int, ...] = (1, 3, 27)
    """Member counts of the training figures (the last is the one the peers are held to)."""
    experts: str | None = None
    """Expert folder for the collection figures (its adroit/door.npz; default $POIL_EXPERTS,
    else the embedded Hopper expert)."""


def run_bench(args: BenchArgs) -> None:
    from poil.bench import main as bench_main

    bench_main(as_json=args.json, peer=args.peer, members=args.members, experts=args.experts)
