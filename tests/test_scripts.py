"""The analysis scripts under scripts/ run on a real run directory and report what they say."""

import importlib.util
import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np

from pendulum import controller_demonstrations, tiny_config
from poil.data.loaders import save_npz
from poil.expert.config import ExpertConfig
from poil.expert.export import export_actor
from poil.nets.policy import PolicySpec, init_policy
from poil.reproduce.experiments import ADROIT, MUJOCO
from poil.train.run import train

SCRIPTS = Path(__file__).parents[1] / "scripts"


def test_action_saturation_reports_each_member_against_the_expert(tmp_path):
    demo = controller_demonstrations(episodes=2)
    save_npz(demo, tmp_path / "demo.npz")
    cfg = tiny_config(
        str(tmp_path / "demo.npz"),
        algo="bc",
        steps=600,
        hidden=(32, 32),
        batch_size=64,
        chunk=300,
        eval_every=600,
        eval_episodes=1,
        head="tanh",
    )
    train(cfg, tmp_path / "run", progress=False)
    out = subprocess.run(
        [sys.executable, str(SCRIPTS / "action_saturation.py"), str(tmp_path / "run")],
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


def test_preference_weights_split_each_member_by_expert_components_at_the_bound(tmp_path):
    demo = controller_demonstrations(episodes=2)
    save_npz(demo, tmp_path / "demo.npz")
    cfg = tiny_config(
        str(tmp_path / "demo.npz"),
        steps=200,
        hidden=(32, 32),
        batch_size=64,
        chunk=100,
        eval_every=200,
        eval_episodes=1,
        head="tanh",
        negative_grad="detach",
    )
    train(cfg, tmp_path / "run", progress=False)

    def run(*args: str) -> subprocess.CompletedProcess:
        script = str(SCRIPTS / "preference_weights.py")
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
    bc = tiny_config(str(tmp_path / "demo.npz"), algo="bc", steps=20, eval_every=20)
    train(bc, tmp_path / "bc", progress=False)
    refused = run(str(tmp_path / "bc"))
    assert refused.returncode != 0 and "a POIL run is needed, got algo 'bc'" in refused.stderr


def _queue_calls() -> list[tuple[str, str, tuple[str, ...]]]:
    """(experiment, scale, methods) of each `poil reproduce` in reproduce_paper.sh's queue."""
    text = (SCRIPTS / "reproduce_paper.sh").read_text()
    queue = text[text.index("queue() {") : text.index("\n}\n", text.index("queue() {"))]
    variables = dict(re.findall(r'local (\w+)="([^"]*)"', queue))
    calls = []
    for line in re.sub(r"\\\n\s*", " ", queue).splitlines():
        if '"${poil[@]}" reproduce' not in line:
            continue
        line = line.split("#")[0].replace('"${common[@]}"', "").replace('"${poil[@]}"', "")
        for name, value in variables.items():
            line = line.replace(f"${name}", value)
        words = shlex.split(line)
        assert words[0] == "reproduce", line
        methods = tuple(words[words.index("--methods") + 1 :]) if "--methods" in words else ()
        calls.append((words[1], words[words.index("--scale") + 1], methods))
    return calls


def test_the_paper_queue_names_known_experiments_scales_and_methods():
    """A name the queue gets wrong stops every lane (the script runs under set -e)."""
    from poil.reproduce.experiments import SCALES, get_experiment, groups
    from poil.reproduce.runner import select

    calls = _queue_calls()
    assert len(calls) >= 8 and {c[0] for c in calls} >= {"table1", "table2", "table3", "table4"}
    for experiment, scale, methods in calls:
        assert scale in SCALES
        exp = get_experiment(experiment)
        assert select(groups(exp.cells), exp.name, (), methods)  # raises on an unknown method


def test_the_paper_queue_reports_where_each_experiment_stands(tmp_path):
    """--status: one `poil status` line per experiment and scale of the queue, then one over
    all of them; nothing run."""
    work = tmp_path / "work"
    out = subprocess.run(
        [str(SCRIPTS / "reproduce_paper.sh"), "--status"],
        env={**os.environ, "WORK": str(work)},
        capture_output=True,
        text=True,
        check=True,
    ).stdout.splitlines()
    expected = list(dict.fromkeys((e, s) for e, s, _ in _queue_calls()))
    *lines, total = out
    assert [tuple(line.split(":")[0].split(" at scale ")) for line in lines] == expected
    assert all(" groups done " in line for line in lines) and not work.exists()
    assert total.startswith(f"All {len(expected)} experiments: ")  # and the whole queue's line


def test_the_claims_script_decides_each_claim_from_the_stores(tmp_path):
    from poil.reproduce.experiments import CHOSEN_READING as R
    from poil.reproduce.store import store_path, write_store

    def rows(experiment, method, task, values, metric="last10_score", sel="traj1", hp="{}"):
        return [
            {
                "experiment": experiment,
                "scale": "full",
                "method": method,
                "task": task,
                "dataset": "d",
                "selection": sel,
                "seed": i,
                "hparams": hp,
                "step": 100000,
                "metric": metric,
                "value": v,
            }
            for i, v in enumerate(values)
        ]

    stores = {
        "table1": rows("table1", "BC", "hopper", [50.0, 60.0])
        + rows("table1", "BC", "hopper", [90.0, 110.0], metric="last10_return"),
        "table1_reading": rows("table1_reading", f"POIL λ=0 · {R}", "hopper", [70.0, 80.0])
        + rows("table1_reading", f"BC · {R}", "hopper", [10.0, 90.0]),
        "table3_reading": rows("table3_reading", f"POIL w/o both · {R}", "door", [0.1, 0.3])
        + rows("table3_reading", f"POIL w/o both · {R}", "pen", [40.0, 50.0]),
        # door from 100 and 500 demonstrations: POIL above MCNN+MLP at 100 only; no BC run
        "table4_reading": [
            r
            for method, sel, v in (
                (f"POIL · {R}", "demos100", 3000.0),
                ("MCNN+MLP", "demos100", 2900.0),
                (f"POIL · {R}", "demos500", 3000.0),
                ("MCNN+MLP", "demos500", 3010.0),
            )
            for r in rows("table4_reading", method, "door", [v], metric="last10_return", sel=sel)
        ],
        "fig2_reading": [
            r
            for beta, lam, v in (
                (0.2, 0.0, 3000.0),
                (0.2, 3.0, 1000.0),
                (1.0, 0.0, 2000.0),
                (1.0, 3.0, 2500.0),
            )
            for r in rows(
                "fig2_reading",
                f"β={beta:g} λ={lam:g} · {R}",
                "hopper",
                [v],
                metric="last10_return",
                hp=json.dumps({"beta": beta, "lam": lam}),
            )
        ],
    }
    for experiment, store in stores.items():
        write_store(store_path(tmp_path, experiment, "full"), store)
    # Table 1's provenance: BC and O-DICE on hopper traj 1 done, 3 members x 100k steps each
    from poil.reproduce import experiments as ex
    from poil.reproduce.refresh import scale_settings
    from poil.reproduce.work import group_dir

    hopper = {
        g.cells[0].algo: g
        for g in ex.groups(ex.get_experiment("table1").cells)
        if g.cells[0].task == "hopper" and g.cells[0].traj == 1
    }
    entries = {
        hopper[a].key: {
            "run_dir": str(group_dir(tmp_path / "w", "full", hopper[a])),
            "wall_s": wall,
            "cpu_cores": 1,
        }
        for a, wall in (("bc", 1200.0), ("odice", 7200.0))
    }
    (tmp_path / "table1" / "full" / "provenance.json").write_text(
        json.dumps({"scale_settings": scale_settings("full"), "groups": entries})
    )
    claims = [
        sys.executable,
        str(SCRIPTS / "claims.py"),
        "--results",
        str(tmp_path),
        "--work",
        str(tmp_path / "w"),
    ]
    out = subprocess.run(claims, capture_output=True, text=True, check=True).stdout
    assert (
        f"| table1_reading:full:BC · {R} | 1 | 75.0 [70.0, 80.0] | 50.0 [10.0, 90.0] | 0.50 |"
        in out
    )
    assert "| table1:full:BC | 1 | 75.0 [70.0, 80.0] | 55.0 [50.0, 60.0] | 1.00 |" in out
    assert "door 0.2, pen 45.0: collapses on 1 of 2 tasks" in out
    # λ = 0 beats λ = 3 at β = 0.2 only; β = 0.2 beats β = 1 at λ = 0 only; (0.2, 0) tops the grid
    assert (
        "fig2_reading:full: hopper λ=0 best at 1 of 2 β, λ=3 below λ=0 at 1 of 2 β, ρ(λ, return) "
        "median +0.00 over 2 β, β=0.2 best at 1 of 2 λ, (β=0.2, λ=0) ranks 1 of 4" in out
    )
    assert (
        "fig2_reading:full: hopper seeds per λ (median / lowest): λ=0 2500 / 2000, λ=3 1750 / 1000"
        in out
    )
    # seed 0 holds the λ = 3 cells here: 1000 and 2500
    assert "fig2_reading:full: hopper λ > 0 per seed (median / lowest): seed=0 1750 / 1000" in out
    assert "fig2:reduced: pending: no run of it yet" in out
    assert (
        f"table4_reading:full: POIL · {R}: door above MCNN+MLP at 1 of 2; door against BC · {R} "
        "pending" in out
    )
    assert "table4:reduced: pending: no run of it yet" in out
    assert "pending: compare: no results store" in out  # Table 2 and 4 have no store here
    # 1200 core-s over 3 x 100k member-steps is 4 ms; O-DICE's 7200 is six times that
    assert (
        "table1:full, 2 groups: bc 4.00 (3 members, 1.00× BC); odice 24.00 (3 members, 6.00× BC)"
        in out
    )
    assert "table3:full: pending" in out
    assert "table1:full: BC 0.100 (1 slices)" in out  # seeds' std 10 over mean 100
    assert "table1_reading:full: pending" in out  # its store has no return rows here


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
        str(SCRIPTS / "curves.py"),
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
        str(SCRIPTS / "action_noise.py"),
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
        str(SCRIPTS / "action_noise.py"),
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
        str(SCRIPTS / "dataset_returns.py"),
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


def test_on_policy_error_is_zero_against_the_policy_itself_and_refuses_a_wrong_expert(tmp_path):
    """With member 0 exported as the 'expert', member 0's error on the states it visits is zero
    and member 1's is not; every visited state falls in one distance bin; an expert with other
    dims is refused by its path."""
    from poil.policy import export_policy

    demo = controller_demonstrations(episodes=2)
    save_npz(demo, tmp_path / "demo.npz")
    cfg = tiny_config(
        str(tmp_path / "demo.npz"),
        algo="bc",
        steps=300,
        hidden=(32, 32),
        batch_size=64,
        chunk=300,
        eval_every=300,
        eval_episodes=1,
    )
    train(cfg, tmp_path / "run", progress=False)
    expert = export_policy(tmp_path / "run", tmp_path / "member0.npz", member=0)

    def run(expert_path: Path) -> subprocess.CompletedProcess:
        cmd = [
            sys.executable,
            str(SCRIPTS / "on_policy_error.py"),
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


def test_figure2_pairs_cells_of_equal_lambda_over_beta_apart_from_equal_lambda():
    spec = importlib.util.spec_from_file_location("claims", SCRIPTS / "claims.py")
    claims = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(claims)
    mean = {
        (0.1, 0.2): 1000.0,
        (0.2, 0.4): 1100.0,
        (0.5, 1.0): 900.0,
        (0.2, 0.2): 1500.0,
        (0.2, 0.0): 3000.0,
    }
    ratio, same_lam = claims.ratio_pairs(mean)
    assert sorted(ratio) == [100.0, 100.0, 200.0]  # λ/β = 2 thrice; λ = 0 left out
    assert same_lam == [500.0]  # λ = 0.2 at β = 0.1 and 0.2


def test_figure2_trend_test_reads_a_grid_that_falls_with_its_columns():
    spec = importlib.util.spec_from_file_location("claims", SCRIPTS / "claims.py")
    claims = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(claims)
    lams = (0.0, 0.2, 0.4, 1.0, 3.0)
    falling = {
        (b, lam): 4000.0 - 300 * i + b for b in (0.1, 0.2, 0.5, 1.0) for i, lam in enumerate(lams)
    }
    p, blocks = claims.falling_trend_p(falling)
    assert blocks == 4 and p < 0.01
    rising = {(b, lam): -v for (b, lam), v in falling.items()}
    assert claims.falling_trend_p(rising)[0] > 0.99
    # A row missing a column is left out; one complete row is not a test.
    partial = {k: v for k, v in falling.items() if k[0] <= 0.2 and k != (0.2, 3.0)}
    assert claims.falling_trend_p(partial) is None


def test_figure2_verdict_applies_the_reports_criteria():
    spec = importlib.util.spec_from_file_location("claims", SCRIPTS / "claims.py")
    claims = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(claims)
    betas, lams = (0.1, 0.2, 0.5, 0.8, 1.0), (0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 3.0)
    # the paper's figure: the return falls with λ and peaks at β = 0.2, on every task
    paper = {(b, lam): 4000.0 - 100 * lam - 50 * abs(b - 0.2) for b in betas for lam in lams}
    tasks = ("halfcheetah", "hopper", "walker2d")
    assert claims.figure2_verdict({t: dict(paper) for t in tasks}).startswith(
        "verdict reproduced: statements 1, 2, 3, 4 hold"
    )
    # rising with λ on one task: (1), (2) and (4) fail there; (3) still holds on all three
    rising = {(b, lam): 4000.0 + 100 * lam - 50 * abs(b - 0.2) for b in betas for lam in lams}
    out = claims.figure2_verdict({"halfcheetah": rising, "hopper": paper, "walker2d": paper})
    assert out == (
        "verdict partly: statement 3 holds; each holds on (1) hopper, walker2d, (2) hopper, "
        "walker2d, (3) halfcheetah, hopper, walker2d, (4) hopper, walker2d"
    )
    # two tasks complete: what they decide, and what the third can still change
    part = {k: v for k, v in paper.items() if k[0] <= 0.2}
    out = claims.figure2_verdict({"halfcheetah": rising, "hopper": paper, "walker2d": part})
    assert out == (
        "verdict pending (84 of 105 cells); on the complete halfcheetah, hopper: statement 3 "
        "holds, statements 1, 2, 4 fail; so partly"
    )
    out = claims.figure2_verdict({"halfcheetah": paper, "hopper": paper, "walker2d": part})
    assert out == (
        "verdict pending (84 of 105 cells); on the complete halfcheetah, hopper: statement 3 "
        "holds, statements 1, 2, 4 open; so partly or reproduced"
    )
    del paper[(1.0, 3.0)]
    assert claims.figure2_verdict({t: paper for t in tasks}) == "verdict pending (102 of 105 cells)"


def test_figure2_seed_lines_tell_a_column_of_failing_seeds_from_one_that_falls():
    spec = importlib.util.spec_from_file_location("claims", SCRIPTS / "claims.py")
    claims = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(claims)
    # at λ > 0 seed 0 fails at every β, seeds 1 and 2 hold their λ = 0 return
    rows = [
        {
            "task": "hopper",
            "seed": seed,
            "metric": metric,
            "hparams": json.dumps({"beta": b, "lam": lam}),
            "value": 1000.0 if lam > 0 and seed == 0 else 3000.0 + seed + b,
        }
        for b in (0.2, 1.0)
        for lam in (0.0, 1.0)
        for seed in range(3)
        for metric in ("return", "last10_return")
    ]
    per_lam, per_seed = claims.lam_seed_lines(rows)
    # λ = 1's median seed is λ = 0's; its lowest is seed 0's failure
    assert per_lam == "hopper seeds per λ (median / lowest): λ=0 3002 / 3000, λ=1 3002 / 1000"
    assert per_seed == (
        "hopper λ > 0 per seed (median / lowest): seed=0 1000 / 1000, seed=1 3002 / 3001, "
        "seed=2 3003 / 3002"
    )


def test_figure2_seed_resampling_counts_the_draws_a_statement_survives():
    spec = importlib.util.spec_from_file_location("claims", SCRIPTS / "claims.py")
    claims = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(claims)
    betas, lams = (0.1, 0.2, 0.5, 0.8, 1.0), (0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 3.0)

    def value(b, lam, seed):  # the paper's grid; seed 0 alone lifts (β = 1, λ = 0.2) over it
        return (
            4000.0
            - 100 * lam
            - 50 * abs(b - 0.2)
            + (1000.0 if (b, lam, seed) == (1.0, 0.2, 0) else 0)
        )

    rows = [
        {
            "task": task,
            "seed": seed,
            "metric": "last10_return",
            "hparams": json.dumps({"beta": b, "lam": lam}),
            "value": value(b, lam, seed),
        }
        for task in ("hopper", "walker2d")
        for b in betas
        for lam in lams
        for seed in range(3)
        if task == "hopper" or b < 1.0  # walker2d incomplete: left out
    ]
    # (β = 0.2, λ = 0) stays the best cell only in the 2³ draws without seed 0
    assert claims.seed_resampling_lines(rows) == [
        "hopper statements held over 27 seed resamplings: (1) 27, (2) 27, (3) 27, (4) 8"
    ]


def test_member_metrics_puts_each_members_training_scalars_beside_its_return(tmp_path):
    demo = controller_demonstrations(episodes=2)
    save_npz(demo, tmp_path / "demo.npz")
    train(tiny_config(str(tmp_path / "demo.npz")), tmp_path / "run", progress=False)
    script = str(SCRIPTS / "member_metrics.py")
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
        assert cells[-1] == f"{member['last10_return']:.1f}"
    (tmp_path / "run" / "metrics.jsonl").write_text("{broken\n")
    bad = subprocess.run(
        [sys.executable, script, str(tmp_path / "run")], capture_output=True, text=True
    )
    assert bad.returncode != 0 and "metrics.jsonl: line 1: expected JSON" in bad.stderr
