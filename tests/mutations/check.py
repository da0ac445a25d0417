"""The planted-defect check: small, realistic bugs planted one at a time in a copy of src/, and
the tests that guard each run against it; every one must fail. Not part of `make test` (a few
minutes); run it before a stop that touches what it covers, and say its count.

    python -m tests.mutations.check            # every mutant: "N of N caught"
    python -m tests.mutations.check NAME ...   # those mutants only

The copy is imported through PYTHONPATH, ahead of the editable install, by the tests and by the
`poil` subprocesses they start; the checkout is never changed. The guarding tests are first run
on the unchanged copy: a test that already fails would "catch" anything.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class Mutant:
    name: str
    file: str  # under src/poil
    old: str  # must occur exactly once
    new: str
    tests: tuple[str, ...]  # pytest arguments: the tests that must fail


ORACLE = ("tests/evaluate/test_oracle.py",)
MUTANTS = (
    Mutant(
        "an episode goes on after terminated, in both stepping paths",
        "evaluate/rollout.py",
        "active[idx[terminated | truncated]] = False",
        "active[idx[truncated]] = False",
        ORACLE,
    ),
    Mutant(
        "an episode goes on after terminated, in the env.step path",
        "evaluate/rollout.py",
        "                if terminated or truncated:\n                    active[j] = False",
        "                if truncated:\n                    active[j] = False",
        ORACLE,
    ),
    Mutant(
        "the last step's reward dropped, in the batched path",
        "evaluate/rollout.py",
        "returns[idx] + r\n",
        "returns[idx] + np.where(terminated | truncated, 0.0, r)\n",
        ORACLE,
    ),
    Mutant(
        "the last step's reward dropped, in the env.step path",
        "evaluate/rollout.py",
        "returns[j] += r\n",
        "returns[j] += 0.0 if (terminated or truncated) else r\n",
        ORACLE,
    ),
    Mutant(
        "the dataset digest over the first 100 rows only",
        "data/dataset.py",
        "h.update(arr.tobytes())",
        "h.update(arr[:100].tobytes())",
        ("tests/data/test_datasets.py", "-k", "digest"),
    ),
    Mutant(
        "MCNN's memory distance on raw observations",
        "algos/mcnn.py",
        "d = jnp.sqrt(jnp.sum((z - z_mem) ** 2, axis=-1, keepdims=True))",
        "d = jnp.sqrt(jnp.sum((obs - mem_obs) ** 2, axis=-1, keepdims=True))",
        ("tests/algos/test_mcnn.py",),
    ),
    Mutant(
        "the headline 'last 10' over the last 11 evaluations",
        "training/summary.py",
        "k = min(LAST_K, len(curve))",
        "k = min(LAST_K + 1, len(curve))",
        ("tests/training/test_headline.py",),
    ),
    Mutant(
        "the dense evaluation window one evaluation short",
        "evaluate/rollout.py",
        "points |= set(range(start + dense_every, total + 1, dense_every))",
        "points |= set(range(start + 2 * dense_every, total + 1, dense_every))",
        ("tests/training/test_headline.py",),
    ),
    Mutant(
        "the bootstrap pools every task slice",
        "reproduce/aggregate.py",
        "draws[i] = stat(np.concatenate([t[rng.integers(0, len(t), len(t))] for t in per_task]))",
        "pool = np.concatenate(per_task)\n"
        "        draws[i] = stat(pool[rng.integers(0, len(pool), len(pool))])",
        ("tests/reproduce/test_aggregate.py",),
    ),
    Mutant(
        "Hopper's reference min and max swapped",
        "envs/tasks.py",
        '_mujoco("hopper", "Hopper-v5", -20.272305, 3234.3)',
        '_mujoco("hopper", "Hopper-v5", 3234.3, -20.272305)',
        ("tests/envs/test_tasks.py", "-k", "reference or hand"),
    ),
    Mutant(
        "a reference score mistyped (door's max)",
        "envs/tasks.py",
        "2880.5693087298737",
        "2880.5693087298",
        ("tests/envs/test_tasks.py", "-k", "reference or hand"),
    ),
    Mutant(
        "two method columns swapped in a rendered header",
        "reproduce/render.py",
        '"| " + " | ".join([*_row_header(exp.layout)[: len(row_keys[0])], *cols]) + " |",',
        '"| " + " | ".join([*_row_header(exp.layout)[: len(row_keys[0])], *cols[1::-1], '
        '*cols[2:]]) + " |",',
        ("tests/reproduce/test_render.py", "-k", "header"),
    ),
    Mutant(
        "a member trains on its neighbour's state",
        "training/loop.py",
        "return [jax.tree.map(lambda x, i=i: x[i : i + 1], tree) for i in range(n)]",
        "return [jax.tree.map(lambda x, i=i: x[(i + 1) % n : (i + 1) % n + 1], tree) "
        "for i in range(n)]",
        ("tests/training/test_loop.py",),
    ),
)


def pytest(copy: Path, args: tuple[str, ...]) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": f"{copy}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-n", "0", *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
    )


def planted(copy: Path, mutant: Mutant) -> None:
    path = copy / "poil" / mutant.file
    text = path.read_text()
    if text.count(mutant.old) != 1:
        raise SystemExit(
            f"mutant {mutant.name!r}: {mutant.old!r} occurs {text.count(mutant.old)} times in "
            f"src/poil/{mutant.file}, expected once (the code moved: update the mutant)"
        )
    path.write_text(text.replace(mutant.old, mutant.new))


def main(names: list[str]) -> int:
    chosen = [m for m in MUTANTS if not names or m.name in names]
    if names and len(chosen) != len(names):
        unknown = sorted(set(names) - {m.name for m in MUTANTS})
        raise SystemExit(
            f"unknown mutants {unknown}: expected names from {[m.name for m in MUTANTS]}"
        )
    with tempfile.TemporaryDirectory(prefix="poil-mutants-") as tmp:
        clean = Path(tmp) / "clean"
        shutil.copytree(ROOT / "src", clean, ignore=shutil.ignore_patterns("__pycache__"))
        for args in dict.fromkeys(m.tests for m in chosen):
            done = pytest(clean, args)
            if done.returncode != 0:
                print(done.stdout[-3000:])
                raise SystemExit(f"the unchanged code fails {' '.join(args)}: fix that first")
        caught = 0
        for mutant in chosen:
            copy = Path(tmp) / "mutant"
            shutil.rmtree(copy, ignore_errors=True)
            shutil.copytree(clean, copy)
            planted(copy, mutant)
            done = pytest(copy, mutant.tests)
            failed = [x for x in done.stdout.splitlines() if x.startswith("FAILED")]
            verdict = "caught" if done.returncode != 0 else "SURVIVED"
            caught += done.returncode != 0
            print(f"{verdict}: {mutant.name} ({' '.join(mutant.tests)})")
            print(f"    src/poil/{mutant.file}: {mutant.old.strip()!r} -> {mutant.new.strip()!r}")
            for line in failed[:2]:
                print(f"    {line}")
    print(f"{caught} of {len(chosen)} caught")
    return 0 if caught == len(chosen) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
