"""The warning about expert actions at the tanh head's clamp is for losses that score them
(log pi(a_E|s)): BC's, not BC-MSE's or MCNN's."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from poil.algos import REGISTRY
from poil.data.loaders import save_npz
from poil.training.run import train
from tests.pendulum import controller_demonstrations, tiny_config

SCORING = {"bc": True, "bc_mse": False, "mcnn": False, "iq_learn": False, "poil": True}


@pytest.mark.parametrize("algo", sorted(SCORING))
def test_only_losses_that_score_expert_actions_warn(tmp_path, capsys, algo):
    assert REGISTRY[algo].scores_expert_actions is SCORING[algo]
    data = controller_demonstrations(episodes=1)
    at_bounds = np.sign(data.actions) * 3.0  # InvertedPendulum's bounds are +-3
    path = tmp_path / "bounds.npz"
    save_npz(dataclasses.replace(data, actions=at_bounds.astype(np.float32)), path)
    cfg = tiny_config(
        str(path), algo=algo, head="tanh", steps=2, chunk=2, eval_every=2, seeds=1, hidden=(4,)
    )
    train(dataclasses.replace(cfg, eval_episodes=1), tmp_path / "run", progress=False)
    warned = "the tanh head clamps them" in capsys.readouterr().err
    assert warned is SCORING[algo]
