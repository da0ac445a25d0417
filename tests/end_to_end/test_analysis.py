"""The diagnostics under analysis/ run on a real run directory and report what they say."""

import json
import re
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np

from poil.data.loaders import load_npz, save_npz
from poil.expert.config import ExpertConfig
from poil.expert.export import export_actor
from poil.nets.policy import PolicySpec, init_policy
from poil.reproduce.experiments import ADROIT, MUJOCO
from poil.training.run import train
from tests import ROOT
from tests.pendulum import controller_demonstrations, tiny_config

ANALYSIS = ROOT / "analysis"
WIDER = dict(hidden=(32, 32), batch_size=64, eval_episodes=1)
"""Wider nets and batches than ``tiny_config``'s, for runs whose statistics the scripts read."""


def test_action_saturation_reports_each_member_against_the_expert(two_demos_path, tmp_path):
    demo = load_npz(two_demos_path)
    cfg = tiny_config(
        two_demos_path, **WIDER, algo="bc", steps=600, chunk=300, eval_every=600, head="tanh"
    )
    train(cfg, tmp_path / "run", progress=False)
    out = subprocess.run(
        [sys.executable, str(ANALYSIS / "action_saturation.py"), str(tmp_path / "run")],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.splitlines()
    rows = [json.loads(line) for line in out if line.startswith("{")]
    assert [r["seed"] for r in rows] == [0, 1]
    # The expert's side, computed here from the first episode (actions in [-3, 3]).
    first = demo.actions[: demo.episode_starts[1]] / 3.0
    for r in rows:
        assert r["head"] == "tanh" and r["algo"] == "bc"
        assert r["expert_at_bound"] == round(float(np.mean(np.abs(first) >= 0.999)), 3)
        assert r["expert_mean_abs"] == round(float(np.mean(np.abs(first))), 3)
        assert 0.0 <= r["policy_at_bound"] <= 1.0
        # BC has learnt something: closer to the expert than always acting 0 would be.
        assert r["mse_to_expert"] < 0.5 * float(np.mean(first**2)), r


def test_preference_weights_split_each_member_by_expert_components_at_the_bound(
    two_demos_path, tmp_path
):
    demo = load_npz(two_demos_path)
    cfg = tiny_config(
        two_demos_path,
        **WIDER,
        steps=200,
        chunk=100,
        eval_every=200,
        head="tanh",
        negative_grad="detach",
    )
    train(cfg, tmp_path / "run", progress=False)

    def run(*args: str) -> subprocess.CompletedProcess:
        script = str(ANALYSIS / "preference_weights.py")
        return subprocess.run([sys.executable, script, *args], capture_output=True, text=True)

    out = run(str(tmp_path / "run"), "--samples", "4")
    assert out.returncode == 0, out.stderr
    rows = [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]
    first = demo.actions[: demo.episode_starts[1]] / 3.0  # the trained episode, in [-1, 1]
    at_bound = np.sum(np.abs(first) >= 0.999, axis=-1)
    for seed in (0, 1):
        mine = [r for r in rows if r["seed"] == seed]
        assert [r["at_bound"] for r in mine] == sorted(int(k) for k in np.unique(at_bound))
        for r in mine:
            assert r["states"] == round(float(np.mean(at_bound == r["at_bound"])), 3)
            assert 0.0 < r["weight"] < 1.0 and r["head"] == "tanh"
        assert abs(sum(r["weight_share"] for r in mine) - 1.0) < 0.01
    bc = tiny_config(two_demos_path, algo="bc", steps=20, eval_every=20)
    train(bc, tmp_path / "bc", progress=False)
    refused = run(str(tmp_path / "bc"))
    assert refused.returncode != 0 and "a POIL run is needed, got algo 'bc'" in refused.stderr


def test_curves_prints_each_methods_seed_mean_return_at_the_steps_asked(tmp_path):
    from poil.reproduce.store import store_path, write_store

    rows = [
        {
            "experiment": "table1",
            "scale": "full",
            "method": m,
            "task": t,
            "dataset": "d",
            "selection": "traj1",
            "seed": seed,
            "hparams": "{}",
            "step": step,
            "metric": metric,
            "value": v + seed,
        }
        for m, t in (("BC", "hopper"), ("MCNN", "walker2d"))
        for seed in (0, 2)
        for step, v in ((1000, 100.0), (2000, 300.0), (3000, 200.0))
        for metric in ("return", "score")
    ]
    write_store(store_path(tmp_path, "table1", "full"), rows)
    cmd = [
        sys.executable,
        str(ANALYSIS / "curves.py"),
        "table1:full",
        "--task",
        "hopper",
        "--steps",
        "1000",
        "3000",
        "5000",
        "--results",
        str(tmp_path),
    ]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    # seeds 0 and 2 add 0 and 2: means 101, 201; the maximum 301 at step 2000; no step 5000
    assert "| hopper | BC | traj1 | 101.0 | 201.0 | — | 301.0 (2000) |" in out
    assert "walker2d" not in out
    missing = subprocess.run(
        cmd[:3] + ["--results", str(tmp_path / "none")], capture_output=True, text=True
    )
    assert missing.returncode == 2 and "no results store" in missing.stderr


def write_expert(spec: PolicySpec, task: str, path: Path) -> None:
    """A random actor of ``spec`` as `poil expert export` writes it (poil-policy/1), labelled
    with ``task`` (whose dims it need not have)."""
    cfg = ExpertConfig(task=task, hidden=spec.hidden)
    export_actor(cfg, spec, init_policy(jax.random.PRNGKey(0), spec), path)


def test_action_noise_rolls_out_the_expert_under_each_sigma(tmp_path):
    """A random tanh actor with Hopper's dims stands in for Table 1's Hopper expert: one line per
    sigma, the noiseless one repeatable; a missing expert file and one with another task's dims
    refused by its path."""
    spec = PolicySpec(11, 3, hidden=(8, 8), head="tanh")
    expert = tmp_path / MUJOCO["hopper"].expert
    expert.parent.mkdir(parents=True)
    write_expert(spec, "hopper", expert)
    cmd = [
        sys.executable,
        str(ANALYSIS / "action_noise.py"),
        "--experts",
        str(tmp_path),
        "--tasks",
        "hopper",
        "--episodes",
        "2",
        "--sigmas",
        "0",
        "0",
        "0.3",
    ]
    lines = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout.splitlines()
    assert [x.split(":")[0] for x in lines] == ["hopper sigma 0"] * 2 + ["hopper sigma 0.3"]
    returns = [float(x.split(": ")[1].split(" ± ")[0]) for x in lines]
    assert returns[0] == returns[1] and returns[2] != returns[0]
    walker2d = PolicySpec(17, 6, hidden=(8, 8), head="tanh")
    write_expert(walker2d, "walker2d", expert)
    out = subprocess.run(cmd, capture_output=True, text=True)
    assert out.returncode == 2 and f"{expert}: expert dims: expected obs_dim 11" in out.stderr
    expert.unlink()
    out = subprocess.run(cmd, capture_output=True, text=True)
    assert out.returncode == 2 and f"{expert}: file not found" in out.stderr
    # Adroit's experts too (Tables 2-4): pen's dims, its 100-step episodes
    pen = PolicySpec(45, 24, hidden=(8,), head="tanh")
    (tmp_path / ADROIT["pen"].expert).parent.mkdir(parents=True, exist_ok=True)
    write_expert(pen, "pen", tmp_path / ADROIT["pen"].expert)
    cmd = [
        sys.executable,
        str(ANALYSIS / "action_noise.py"),
        "--experts",
        str(tmp_path),
        "--tasks",
        "pen",
        "--episodes",
        "1",
        "--sigmas",
        "0",
    ]
    lines = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout.splitlines()
    assert [x.split(":")[0] for x in lines] == ["pen sigma 0"]


def test_dataset_returns_summarises_each_selection_and_refuses_a_bad_one(tmp_path):
    demo = controller_demonstrations(episodes=3)
    demo.rewards[: demo.episode_starts[1]] *= 0.5  # episodes of unequal return
    save_npz(demo, tmp_path / "demo.npz")
    returns = demo.episode_returns()
    cmd = [
        sys.executable,
        str(ANALYSIS / "dataset_returns.py"),
        str(tmp_path / "demo.npz"),
        "--demos",
        "1",
        "--traj",
        "2",
    ]
    lines = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout.splitlines()
    assert [x.split(":")[0] for x in lines] == ["all", "demos 1", "traj 2"]
    assert f"3 episodes, return {returns.mean():.1f} ± {returns.std():.1f}" in lines[0]
    assert f"1 episodes, return {returns[0]:.1f} ± 0.0" in lines[1]
    assert f"return {returns[1]:.1f} ± 0.0" in lines[2]
    out = subprocess.run(cmd[:3] + ["--demos", "4"], capture_output=True, text=True)
    assert out.returncode == 2 and "expected demos in 1..3" in out.stderr
    below = float(np.median(returns))  # the first episode returns less
    out = subprocess.run(
        [*cmd[:3], "--below", str(below)], capture_output=True, text=True, check=True
    ).stdout
    rest = returns[returns >= below].mean()
    assert f"return < {below:g}: 33.3% (33.3% running the full" in out
    assert f"the rest {rest:.1f}" in out and "(0.0% end before" in out


def test_on_policy_error_is_zero_against_the_policy_itself_and_refuses_a_wrong_expert(
    two_demos_path, tmp_path
):
    """With member 0 exported as the 'expert', member 0's error on the states it visits is zero
    and member 1's is not; every visited state falls in one distance bin; an expert with other
    dims is refused by its path."""
    from poil.policy import export_policy

    cfg = tiny_config(two_demos_path, **WIDER, algo="bc", steps=300, chunk=300, eval_every=300)
    train(cfg, tmp_path / "run", progress=False)
    expert = export_policy(tmp_path / "run", tmp_path / "member0.npz", member=0)

    def run(expert_path: Path) -> subprocess.CompletedProcess:
        cmd = [
            sys.executable,
            str(ANALYSIS / "on_policy_error.py"),
            str(tmp_path / "run"),
            "--expert",
            str(expert_path),
            "--episodes",
            "2",
        ]
        return subprocess.run(cmd, capture_output=True, text=True)

    out = run(expert)
    assert out.returncode == 0, out.stderr
    rows = [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]
    assert [r["seed"] for r in rows] == [0, 1]
    assert rows[0]["mse_on_policy"] == 0.0 and rows[1]["mse_on_policy"] > 0.0
    for r in rows:
        assert 0 < r["length"] <= 1000 and 0 <= r["first_far"] <= r["length"]
        assert abs(sum(b["fraction"] for b in r["bins"].values()) - 1.0) < 2e-3
    other = PolicySpec(5, 2, hidden=(8,), head="tanh")
    write_expert(other, "hopper", tmp_path / "other.npz")
    out = run(tmp_path / "other.npz")
    assert out.returncode == 2 and f"{tmp_path / 'other.npz'}: expert dims" in out.stderr


def test_member_metrics_puts_each_members_training_scalars_beside_its_return(
    two_demos_path, tmp_path
):
    train(tiny_config(two_demos_path), tmp_path / "run", progress=False)
    script = str(ANALYSIS / "member_metrics.py")
    out = subprocess.run(
        [
            sys.executable,
            script,
            str(tmp_path / "run"),
            "--window",
            "2",
            "--keys",
            "log_std",
            "nope",
        ],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0, out.stderr
    rows = [line for line in out.stdout.splitlines() if re.match(r"\| \d", line)]
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())["members"]
    logged = [
        json.loads(x) for x in (tmp_path / "run" / "metrics.jsonl").read_text().split("\n") if x
    ]
    for row, member in zip(rows, summary, strict=True):
        cells = [c.strip() for c in row.strip("|").split("|")]
        mine = sorted(
            (r for r in logged if r["member"] == member["member"]), key=lambda r: r["step"]
        )[-2:]
        assert cells[1] == str(member["seed"])
        assert float(cells[-3]) == float(f"{np.mean([r['log_std'] for r in mine]):.3g}")
        assert cells[-2] == "—"  # a metric the run did not log
        assert cells[-1] == f"{member['last_k_return']:.1f}"
    (tmp_path / "run" / "metrics.jsonl").write_text("{broken\n")
    bad = subprocess.run(
        [sys.executable, script, str(tmp_path / "run")], capture_output=True, text=True
    )
    assert bad.returncode != 0 and "metrics.jsonl: line 1: expected JSON" in bad.stderr
