"""``poil bench``: training and evaluation throughput on this machine, against its limits.

Everything is measured in one process tree, at the same time, so ratios are meaningful:

* training: POIL (obs 17, act 6, batch 256, 2x256 policy) for 1, 3 and 27 members, steps/s per
  member and aggregate member-steps/s after compilation (compile time apart), members split
  across the devices as in training (``poil.training.loop``: one per core on a CPU,
  ``poil.devices``; all on one GPU), with the device recorded (``device_info``);
* the float32 matmul roofline: GFLOP/s of a large matmul, and the FLOPs of one POIL step from
  XLA's cost analysis, so throughput is also a fraction of that roofline;
* evaluation: HalfCheetah-v5 environment steps/s with 27 members x 10 episodes through poil's
  evaluator (batched stepping, ``poil.envs.batch``), against a plain loop (one env,
  one policy call per step) and bare stepping;
* collection (``poil collect``): environment steps/s of one worker and of two, to a Minari
  dataset and to ``.npz``, against bare ``env.step`` replaying the very same episodes (same
  resets, same actions, so the same physics work), each from imported modules and counting the
  making of its environments (a worker steps its environments as one batch,
  ``poil.envs.batch``, with the numbers ``env.step`` gives): door from
  the experts folder (``--experts`` or ``$POIL_EXPERTS``) when it holds ``adroit/door.npz``,
  else Hopper from the embedded expert;
* start-up: ``poil --help`` wall time, and two identical small ``poil train`` runs with one
  fresh compilation cache (time to the first line on screen, first chunk with compilation,
  wall time, peak RSS of each);
* peak resident memory;
* the PyTorch peers given with ``--peer``, when torch is importable: the eager one
  (``peer_torch_poil.py``, one member) and the ``torch.func.vmap`` ensemble
  (``peer_torch_vmap.py``, 27 members); the 27-member ratio is poil against the better of the
  two.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from poil.algos import get_algorithm
from poil.data.expert_files import experts_folder
from poil.nets.policy import PolicySpec, act, init_policy
from poil.training.loop import Trainer, member_devices
from poil.types import DataStats

OBS, ACT, BATCH = 17, 6, 256


def matmul_gflops(n: int = 2048, seconds: float = 2.0) -> float:
    a = jnp.ones((n, n), jnp.float32)
    f = jax.jit(lambda x: x @ x)
    f(a).block_until_ready()
    reps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        out = f(a)
        reps += 1
    out.block_until_ready()
    return 2 * n**3 * reps / (time.perf_counter() - t0) / 1e9


def synthetic_trainer(
    members: int,
    *,
    algo: str = "poil",
    obs: int = OBS,
    act: int = ACT,
    batch: int = BATCH,
    rows: int = 1000,
) -> Trainer:
    """A trainer of ``members`` default-hyper-parameter members on random expert data (every
    field an algorithm may train on: transitions for the value-based ones)."""
    entry = get_algorithm(algo)
    rng = np.random.default_rng(0)
    data = {
        "observations": rng.normal(size=(rows, obs)).astype(np.float32),
        "actions": rng.uniform(-1, 1, (rows, act)).astype(np.float32),
        "next_observations": rng.normal(size=(rows, obs)).astype(np.float32),
        "terminations": np.zeros(rows, np.float32),
    }
    stats = DataStats(jnp.zeros(obs), jnp.ones(obs), -jnp.ones(act), jnp.ones(act))
    return Trainer(
        entry,
        entry.make_config(PolicySpec(obs, act)),
        [entry.default_hparams()] * members,
        list(range(members)),
        data,
        stats,
        batch,
    )


def step_flops(**shape: Any) -> float:
    """FLOPs of one update of one member (POIL at the bench's shapes unless ``shape`` says
    otherwise: ``synthetic_trainer``'s keywords), from XLA's cost analysis of a 1-step chunk."""
    trainer = synthetic_trainer(1, **shape)
    state = trainer.init()
    fn = trainer._chunk_fn(1)
    args = (state.algo_state, state.data_key, trainer.hp, trainer.device_data[0])
    compiled = fn.lower(*args).compile()
    cost = compiled.cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost
    return float(cost["flops"])


def train_throughput(
    members: int, chunk: int = 1000, repeats: int = 2, warmup: int = 1, **shape: Any
) -> dict[str, float]:
    """Steady-state steps/s (mean of ``repeats`` chunks after compilation and ``warmup``
    untimed chunks), and the compile time apart. The first chunk after compilation runs a few
    per cent slower than the ones after it (benchmarks/RESULTS.md); a 100k-step run is a
    hundred chunks, so the steady state is its rate."""
    trainer = synthetic_trainer(members, **shape)
    state = trainer.init()
    t0 = time.perf_counter()
    state, _ = trainer.run(state, chunk)
    first = time.perf_counter() - t0
    for _ in range(warmup):
        state, _ = trainer.run(state, chunk)
    t0 = time.perf_counter()
    for _ in range(repeats):
        state, _ = trainer.run(state, chunk)
    per_chunk = (time.perf_counter() - t0) / repeats
    return {
        "members": members,
        "devices": len(member_devices(members)),
        "steps_per_s_per_member": chunk / per_chunk,
        "member_steps_per_s": chunk * members / per_chunk,
        "compile_s": max(first - per_chunk, 0.0),
    }


def eval_throughput(members: int = 27, episodes: int = 10) -> dict[str, float]:
    from poil.envs.tasks import get_task
    from poil.evaluate.rollout import Evaluator

    task = get_task("halfcheetah")
    spec = PolicySpec(OBS, ACT)
    keys = jax.random.split(jax.random.PRNGKey(0), members)
    params = jax.vmap(lambda k: init_policy(k, spec))(keys)
    evaluator = Evaluator(task, spec, members, episodes)
    evaluator(params)  # compile
    t0 = time.perf_counter()
    result = evaluator(params)
    dt = time.perf_counter() - t0
    evaluator.close()
    batched = float(result.lengths.sum()) / dt

    env = task.make_env()
    one = jax.tree.map(lambda x: x[0], params)
    policy = jax.jit(lambda p, o: act(spec, p, o))
    obs, _ = env.reset(seed=0)
    policy(one, obs.astype(np.float32)).block_until_ready()
    n = 5000
    t0 = time.perf_counter()
    for _ in range(n):
        obs, _, terminated, truncated, _ = env.step(np.asarray(policy(one, obs.astype(np.float32))))
        if terminated or truncated:
            obs, _ = env.reset()
    plain = n / (time.perf_counter() - t0)
    actions = np.random.default_rng(0).uniform(-1, 1, (n, ACT)).astype(np.float32)
    env.reset(seed=0)
    t0 = time.perf_counter()
    for i in range(n):
        _, _, terminated, truncated, _ = env.step(actions[i])
        if terminated or truncated:
            env.reset()
    bare = n / (time.perf_counter() - t0)
    env.close()
    return {
        "eval_env_steps_per_s": batched,
        "eval_plain_loop_env_steps_per_s": plain,
        "eval_bare_env_steps_per_s": bare,
    }


def peer_throughput(peer: Path, steps: int = 2000) -> dict[str, float | None]:
    """The eager peer: one process with two threads, and two one-thread processes at once."""
    try:
        import torch  # noqa: F401
    except ImportError:
        return {"peer_steps_per_s": None, "peer_best_aggregate_steps_per_s": None}

    def launch(threads: int) -> subprocess.Popen:
        args = [sys.executable, str(peer), "--steps", str(steps), "--obs", str(OBS)]
        args += ["--act", str(ACT), "--batch", str(BATCH), "--threads", str(threads)]
        return subprocess.Popen(args, stdout=subprocess.PIPE, text=True)

    single = _rate(launch(2))
    pair = [launch(1), launch(1)]
    aggregate = sum(_rate(p) for p in pair)
    return {"peer_steps_per_s": single, "peer_best_aggregate_steps_per_s": max(single, aggregate)}


def vmap_peer_throughput(peer: Path, members: int = 27, steps: int = 300) -> dict[str, Any]:
    """The torch.func.vmap ensemble peer: ``members`` members in one process (all threads),
    and in two one-thread processes of half the members each (the better of the two)."""
    try:
        import torch  # noqa: F401
    except ImportError:
        return {"vmap_peer_member_steps_per_s": None}

    def launch(m: int, threads: int) -> subprocess.Popen:
        args = [sys.executable, str(peer), "--members", str(m), "--steps", str(steps)]
        args += ["--obs", str(OBS), "--act", str(ACT), "--batch", str(BATCH)]
        args += ["--threads", str(threads)]
        return subprocess.Popen(args, stdout=subprocess.PIPE, text=True)

    single = _rate(launch(members, 0))
    pair = [launch(members // 2, 1), launch(members - members // 2, 1)]
    aggregate = sum(_rate(p) for p in pair)
    return {"vmap_peer_members": members, "vmap_peer_member_steps_per_s": max(single, aggregate)}


def _rate(proc: subprocess.Popen) -> float:
    out, _ = proc.communicate()
    if proc.returncode:
        raise RuntimeError(f"{proc.args}: exit status {proc.returncode}")
    return float(out.strip().split()[-1])


def _collect_source(experts: Path | None) -> tuple[str, str, int]:
    """(task, expert file, episodes) that the collection figures use."""
    door = None if experts is None else Path(experts) / "adroit" / "door.npz"
    if door is not None and door.is_file():
        return "door", str(door), 200  # 40k steps
    from poil.embedded import expert_path

    return "hopper", str(expert_path("hopper")), 40  # 40k steps


def _bare_steps(task_name: str, episodes: list[Any]) -> float:
    """Seconds of bare ``env.step`` replaying ``episodes`` (same resets, same actions), the
    environment's making included."""
    from poil.envs.tasks import get_task

    t0 = time.perf_counter()
    env = get_task(task_name).make_env()
    for i, ep in enumerate(episodes):
        env.reset(seed=i)
        for a in ep.actions:
            env.step(a)
    env.close()
    return time.perf_counter() - t0


def collect_throughput(
    experts: Path | None, workers: int = 2, repeats: int = 3, episodes: int | None = None
) -> dict[str, Any]:
    """``poil collect`` against bare ``env.step`` on the same episodes (module docstring):
    whole runs of one worker and of the bare loop in ``repeats`` alternating pairs, best time
    against best time as ``timeit`` reports (on a shared machine a core's speed drifts by up to
    a fifth from one run to the next, and interference only ever adds time), the pairs' ratios
    and their median beside it. ``episodes``: fewer than the figure's (tests)."""
    import minari

    from poil.data.collect import collect, collect_npz
    from poil.envs.tasks import get_task

    task_name, expert, default_episodes = _collect_source(experts)
    kw = dict(episodes=episodes or default_episodes, actions="sample", seed=0, progress=False)
    # Both sides start with the modules imported (a process pays that once: start-up below)
    # and count the making of their own environments.
    get_task(task_name).make_env().close()
    with tempfile.TemporaryDirectory() as tmp:

        def timed_collect(name: str, n: int) -> tuple[float, str]:
            t0 = time.perf_counter()
            path = collect(
                expert,
                task_name,
                dataset_id=f"bench/{name}-v0",
                root=tmp,
                **kw,
                workers=n,
                overwrite=True,
            )
            return time.perf_counter() - t0, path

        one_s, path = timed_collect("one", 1)
        data = list(minari.MinariDataset(Path(path) / "data").iterate_episodes())
        steps = sum(len(e.rewards) for e in data)
        pairs = [(one_s, _bare_steps(task_name, data))]
        for _ in range(repeats - 1):
            pairs.append((timed_collect("one", 1)[0], _bare_steps(task_name, data)))
        two_s, _ = timed_collect("two", workers)
        t0 = time.perf_counter()
        collect_npz(expert, task_name, Path(tmp) / "one.npz", **kw)
        npz_s = time.perf_counter() - t0
    ratios = sorted(bare_s / one_s for one_s, bare_s in pairs)
    one_s, bare_s = min(p[0] for p in pairs), min(p[1] for p in pairs)
    one, bare, two = steps / one_s, steps / bare_s, steps / two_s
    return {
        "collect_task": task_name,
        "collect_steps": steps,
        "collect_repeats": repeats,
        "collect_steps_per_s": one,
        "collect_npz_steps_per_s": steps / npz_s,
        f"collect_{workers}_workers_steps_per_s": two,
        "collect_bare_env_steps_per_s": bare,
        "collect_vs_bare": one / bare,
        "collect_vs_bare_each": ratios,
        "collect_vs_bare_median": ratios[len(ratios) // 2],
        f"collect_{workers}_workers_vs_bare_per_core": two / workers / bare,
        "collect_minari_vs_npz": one / (steps / npz_s),
    }


def startup_times() -> dict[str, Any]:
    """``poil --help``, and two identical small ``poil train`` runs sharing one fresh
    compilation cache: time to the first line on screen, first chunk (with compilation), wall
    time and peak RSS of each (module docstring)."""
    from poil.embedded import demos_path
    from poil.training.run_dir import RunDir

    poil = [sys.executable, "-m", "poil.cli"]
    t0 = time.perf_counter()
    subprocess.run([*poil, "--help"], capture_output=True, check=True)
    out: dict[str, Any] = {"help_s": time.perf_counter() - t0}
    with tempfile.TemporaryDirectory() as tmp:
        env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_COMPILATION")}
        env["POIL_COMPILE_CACHE"] = str(Path(tmp) / "cache")
        # On a GPU this process already holds JAX's preallocated share of its memory (75%): a
        # child preallocating as much would run out (JAX's GPU memory notes); it allocates as
        # it goes instead. The CPU backend ignores the variable.
        env.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
        for run in ("first", "second"):
            args = [
                *poil,
                "train",
                "--algo",
                "poil",
                "--task",
                "hopper",
                "--dataset",
                str(demos_path("hopper")),
                "--steps",
                "2000",
                "--seeds",
                "3",
                "--eval-every",
                "0",
                "--eval-dense-window",
                "0",
                "--eval-episodes",
                "1",
                "--progress",
                "--out",
                str(Path(tmp) / run),
            ]
            before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
            t0 = time.perf_counter()
            proc = subprocess.Popen(
                args, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, env=env
            )
            first_line = None
            for _line in proc.stderr:
                if first_line is None:
                    first_line = time.perf_counter() - t0
            if proc.wait():
                raise RuntimeError(f"poil train exited with status {proc.returncode}")
            timing = [t for t in RunDir(Path(tmp) / run).timings() if "train_s" in t]  # chunks
            rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
            out[f"train_{run}_run"] = {
                "first_output_s": first_line,
                "first_chunk_s": timing[0]["train_s"],
                "second_chunk_s": timing[1]["train_s"],
                "compile_s": max(timing[0]["train_s"] - timing[1]["train_s"], 0.0),
                "wall_s": time.perf_counter() - t0,
                "peak_rss_mb": max(rss, before) / 1024,
            }
    return out


def device_info() -> dict[str, Any]:
    """What trained: JAX's default backend (``cpu``, ``gpu``), the kind of its first device
    (``cpu``, ``NVIDIA H100 80GB HBM3``), how many of them and the CPU devices beside them."""
    device = jax.devices()[0]
    return {
        "platform": jax.default_backend(),
        "device": device.device_kind,
        "device_count": jax.local_device_count(),
        "cpu_devices": len(jax.local_devices(backend="cpu")),
    }


def run_bench(
    peer: Path | None = None,
    members: tuple[int, ...] = (1, 3, 27),
    experts: Path | None = None,
    vmap_peer: Path | None = None,
) -> dict[str, Any]:
    gflops = matmul_gflops()
    flops = step_flops()
    train = {m: train_throughput(m) for m in members}
    result: dict[str, Any] = {
        **device_info(),
        "cpu_count": os.cpu_count(),
        "matmul_gflops": gflops,
        "poil_step_mflops": flops / 1e6,
        "train": list(train.values()),
        "train_steps_per_s": train[members[0]]["steps_per_s_per_member"],
        "train_member_steps_per_s": train[members[-1]]["member_steps_per_s"],
        "roofline_fraction": train[members[-1]]["member_steps_per_s"] * flops / (gflops * 1e9),
    }
    result.update(eval_throughput())
    experts = experts_folder(experts)
    result.update(collect_throughput(experts if experts and experts.exists() else None))
    result.update(startup_times())
    if peer is not None and peer.name != "peer_torch_poil.py":
        raise ValueError(f"peer: expected peer_torch_poil.py, got {peer}")
    result.update(peer_throughput(peer) if peer is not None else {"peer_steps_per_s": None})
    if vmap_peer is not None:
        result.update(vmap_peer_throughput(vmap_peer, members=members[-1]))
    best = [
        v
        for v in (
            result.get("peer_best_aggregate_steps_per_s"),
            result.get("vmap_peer_member_steps_per_s"),
        )
        if v
    ]
    if best:
        result["ratio_1_member_vs_eager_peer"] = (
            result["train_steps_per_s"] / result["peer_steps_per_s"]
            if result.get("peer_steps_per_s")
            else None
        )
        result[f"ratio_{members[-1]}_members_vs_best_peer"] = result[
            "train_member_steps_per_s"
        ] / max(best)
    result["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return result


def main(
    as_json: bool = False,
    peer: tuple[str, ...] = (),
    members: tuple[int, ...] = (1, 3, 27),
    experts: str | None = None,
) -> None:
    paths = [Path(p) for p in peer]
    eager = next((p for p in paths if p.name == "peer_torch_poil.py"), None)
    ensemble = next((p for p in paths if p.name == "peer_torch_vmap.py"), None)
    unknown = [str(p) for p in paths if p not in (eager, ensemble)]
    if unknown:
        raise ValueError(f"--peer: expected peer_torch_poil.py or peer_torch_vmap.py: {unknown}")
    result = run_bench(eager, members, Path(experts) if experts else None, ensemble)
    if as_json:
        print(json.dumps(result))
        return
    for k, v in result.items():
        print(f"{k}: {v}")
