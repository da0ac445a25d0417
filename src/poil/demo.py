"""``make demo``: POIL and BC from one embedded Hopper demonstration, 3 seeds each.

The demonstration is trajectory 1 of the set poil ships (``embedded:hopper``: 10 deterministic
episodes of a TD3 expert that ``poil expert train`` made; see ``poil/assets/hopper/DATA_CARD.md``),
so the demo needs no data step, no ``../shared`` and no network. POIL (beta 0.2, lambda 0) and BC
train 3 seeds at once each, on the gauss head, and are evaluated with the shared protocol at a
short budget (every 2000 steps, every 1000 over the last 5000, 5 episodes per evaluation). Prints
a table (last-10 return, mean +- std over seeds, D4RL-normalised score; the expert's return) and
writes ``learning_curves.png`` beside the runs.
"""

from __future__ import annotations

import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from poil import embedded, plotting
from poil.envs.tasks import get_task
from poil.training.run import TrainConfig, train
from poil.training.run_dir import RunDir

DEMO_SET = "hopper"
METHODS = (
    ("POIL (beta 0.2, lambda 0)", "poil", {"beta": (0.2,), "bc_weight": (0.0,)}),
    ("BC", "bc", {}),
)


def _curve(run_dir: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(steps, mean, std over members) of the per-member mean evaluation return."""
    per_member: dict[int, dict[int, list[float]]] = defaultdict(lambda: defaultdict(list))
    for row in RunDir(run_dir).eval_rows():
        per_member[int(row["step"])][int(row["member"])].append(float(row["return"]))
    steps = np.array(sorted(per_member))
    means = [[np.mean(v) for v in per_member[s].values()] for s in steps]
    return steps, np.array([np.mean(m) for m in means]), np.array([np.std(m) for m in means])


def plot_curves(out: Path, runs: dict[str, Path], expert_return: float, title: str) -> Path:
    fig, ax = plotting.pyplot().subplots(figsize=(6.5, 4))
    for label, run_dir in runs.items():
        plotting.band(ax, *_curve(run_dir), label=label)
    ax.axhline(expert_return, color="k", ls="--", lw=1, label="expert (10 episodes)")
    ax.set(xlabel="gradient steps", ylabel="return (mean over seeds, band: std)", title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return plotting.save(fig, out / "learning_curves.png")[0]


def run_demo(
    out: Path = Path("runs/demo"),
    steps: int = 20_000,
    seeds: int = 3,
    eval_every: int = 2_000,
    eval_dense_every: int = 1_000,
    eval_dense_window: int = 5_000,
    eval_episodes: int = 5,
    progress: bool = True,
) -> dict[str, Any]:
    """Train and evaluate both methods (resuming finished or interrupted runs); returns the
    table rows and the figure's path."""
    out = Path(out)
    card = embedded.card(DEMO_SET)
    task = get_task(card["task"])
    expert = card["expert_return"]
    rows, runs = [], {}
    for label, algo, extra in METHODS:
        cfg = TrainConfig.build(
            algo=algo,
            task=card["task"],
            dataset=f"embedded:{DEMO_SET}",
            traj=1,
            steps=steps,
            seeds=seeds,
            eval_every=eval_every,
            eval_dense_every=eval_dense_every,
            eval_dense_window=eval_dense_window,
            eval_episodes=eval_episodes,
            **extra,
        )
        t0 = time.perf_counter()
        run_dir = out / f"{algo}-{cfg.digest()}"  # another budget gets its own run directory
        summary = train(cfg, run_dir, resume=True, progress=progress)
        group = summary["groups"][0]
        rows.append(
            {
                "method": label,
                "return": group["last_k_return"],
                "score": group.get("last_k_score"),
                "wall_s": time.perf_counter() - t0,
            }
        )
        runs[label] = run_dir
    figure = plot_curves(
        out, runs, expert["mean"], f"{task.env_id}: one demonstration, {seeds} seeds"
    )
    video = film_poil(runs[METHODS[0][0]], task, out)
    return {
        "rows": rows,
        "expert": expert,
        "task": task,
        "figure": figure,
        "seeds": seeds,
        "video": video,
    }


VIDEO_STEPS = 300
"""Steps of the demo's film (2.4 s of Hopper at 125 frames/s; offscreen rendering on a CPU
takes about 10-20 frames/s)."""


def film_poil(run_dir: Path, task: Any, out: Path) -> dict[str, Any] | None:
    """A short MP4 of POIL's best policy (member 0), or None without the video extra."""
    import importlib.util

    if importlib.util.find_spec("imageio_ffmpeg") is None:
        return None
    from poil.evaluate.video import record
    from poil.policy import load_policy

    policy = load_policy(run_dir, 0, which="best")
    return record(policy, task, out / "poil_policy.mp4", size=(320, 240), max_steps=VIDEO_STEPS)


def format_table(result: dict[str, Any]) -> str:
    task, expert = result["task"], result["expert"]
    score = task.normalized_score(expert["mean"])
    lines = [
        f"{task.env_id}, one demonstration (embedded:{DEMO_SET} traj 1), "
        f"{result['seeds']} seeds; last-10 evaluations, mean ± std over seeds",
        "",
        "| method | return | normalised score | wall time |",
        "|---|---|---|---|",
    ]
    for r in result["rows"]:
        s = r["score"]
        lines.append(
            f"| {r['method']} | {r['return']['mean']:.1f} ± {r['return']['std']:.1f} | "
            + ("n/a" if s is None else f"{s['mean']:.1f} ± {s['std']:.1f}")
            + f" | {r['wall_s']:.0f} s |"
        )
    lines.append(
        f"| expert (10 episodes) | {expert['mean']:.1f} ± {expert['std']:.1f} | "
        + ("n/a" if score is None else f"{score:.1f}")
        + " | |"
    )
    lines += ["", f"learning curves: {result['figure']}"]
    v = result.get("video")
    lines.append(
        "POIL's policy: (pip install 'poil[video]' to film it)"
        if v is None
        else f"POIL's policy: {v['file']} ({v['frames']} frames {v['width']}x{v['height']}, "
        f"return {v['returns'][0]:.0f} over the {v['frames'] - 1} steps filmed)"
    )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    import argparse

    summary = __doc__.split("\n\n")[0]
    argparse.ArgumentParser(
        prog="python -m poil.demo", description=summary, epilog=__doc__.split("\n\n", 1)[1]
    ).parse_args(argv)  # --help answers; the demo takes no arguments
    from poil.evaluate.video import use_offscreen_gl

    use_offscreen_gl()  # before MuJoCo is imported
    print("poil demo: POIL and BC from one embedded Hopper demonstration (no data step)\n")
    t0 = time.perf_counter()
    result = run_demo()
    print(format_table(result))
    print(f"\ndemo wall time: {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
