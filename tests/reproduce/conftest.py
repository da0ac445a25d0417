"""The tiny experiment the ``poil reproduce`` tests run."""

import pytest

from poil.reproduce import experiments as ex
from tests.expert_files import hopper_experts


@pytest.fixture
def tiny(monkeypatch, tmp_path):
    """A two-group experiment on the embedded Hopper expert standing in for ../shared."""
    experts = hopper_experts(tmp_path)
    data = ex.DataSpec("mujoco/hopper.npz", "hopper", 1, "mean")
    lam1, lam0 = ex.hp_items(beta=0.2, lam=1.0), ex.hp_items(beta=0.2, lam=0.0)
    cells = (
        ex.Cell("tiny", "BC", "bc", "hopper", data, traj=1),
        ex.Cell("tiny", "POIL λ=1", "poil", "hopper", data, traj=1, hparams=lam1),
        ex.Cell("tiny", "POIL λ=0", "poil", "hopper", data, traj=1, hparams=lam0),
        ex.Cell("tiny", "DMIL", "dmil", "hopper", data, traj=1),
    )
    monkeypatch.setitem(ex.EXPERIMENTS, "tiny", ex.Experiment("tiny", "-", "tiny", cells))
    monkeypatch.setitem(ex.SCALES, "smoke", ex.Scale("smoke", 40, 2, 20, 20, 20, 1, max_demos=1))
    return {
        "experts": experts,
        "work": tmp_path / "work",
        "results": tmp_path / "results",
        "data_root": tmp_path / "minari",
    }
