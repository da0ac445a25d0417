"""Every config poil has recorded still loads, and gives the digest (the run directory) it was
recorded under, now that each algorithm declares its parameters once (``poil.algos.params``).

``tests/algos/fixtures/config_records.json`` was written by the ``TrainConfig`` of the 15 shared
fields (commit 62efd11): the digest of every group of every experiment at every scale, and records
(``config.json``'s ``config``) of each algorithm with each of its parameters set, of those
groups (one per distinct setting) and of the run directories of the machine's queue then."""

import json
from pathlib import Path

import pytest

from poil.algos import REGISTRY
from poil.algos.params import PARAMS, RECORD_NAMES, to_record
from poil.reproduce.experiments import EXPERIMENTS, groups
from poil.reproduce.model import SCALES
from poil.reproduce.runner import train_config
from poil.training.config import TrainConfig

RECORDED = json.loads((Path(__file__).parent / "fixtures" / "config_records.json").read_text())


def _json(value):
    return json.loads(json.dumps(value))


@pytest.mark.parametrize("digest", sorted(RECORDED["records"]))
def test_a_recorded_config_loads_back_to_the_same_record_and_digest(digest):
    record = RECORDED["records"][digest]
    cfg = TrainConfig.from_json(record)
    assert _json(cfg.to_json()) == record
    assert cfg.digest() == digest
    cfg.params.validate()


def test_every_experiment_group_keeps_its_digest():
    now = {
        train_config(g, scale, "<data>/" + str(g.cells[0].data)).digest()
        for e in EXPERIMENTS.values()
        for scale in SCALES.values()
        for g in groups(e.cells)
        if not g.cells[0].missing
    }
    lost = set(RECORDED["group_digests"]) - now
    assert not lost, f"{len(lost)} recorded groups now make another config, e.g. {sorted(lost)[:3]}"


def test_the_records_cover_every_algorithm_and_parameter():
    """The fixture would not catch a renamed record name it never held."""
    seen = {
        (r["algo"], k)
        for r in RECORDED["records"].values()
        for k in RECORD_NAMES
        if r[k] is not None
    }
    for algo, cls in PARAMS.items():
        for name in cls.declared():
            assert (algo, cls.record_name(name)) in seen, (algo, name)


def test_each_algorithm_declares_what_its_code_uses():
    """One declaration: the registry's hyper-parameters are the params' traced fields, its
    options the params' options, each ``Config`` takes every option, and the defaults the
    algorithm trains with are the declared ones."""
    assert set(PARAMS) == set(REGISTRY)
    for name, algo in REGISTRY.items():
        cls = PARAMS[name]
        hp = algo.default_hparams()
        assert algo.hparam_names == cls.hparam_names()
        for field in cls.hparam_names():
            assert float(getattr(hp, field)) == pytest.approx(cls.default(field)), (name, field)
        config = algo.make_config(None)
        for field in cls.option_names():
            assert getattr(config, field) == cls.default(field), (name, field)


def test_a_record_name_maps_to_the_algorithms_own_name():
    cfg = TrainConfig.build(algo="mcnn", distance_scale=(0.5,), memory_frac=0.2)
    record = cfg.to_json()
    assert record["lam"] == (0.5,) and record["memory_frac"] == 0.2 and record["beta"] is None
    assert to_record(cfg.params) == {k: record[k] for k in RECORD_NAMES}
    assert TrainConfig.from_json(record) == cfg
    with pytest.raises(ValueError, match="bc has no parameter --lam"):
        TrainConfig.from_json({**TrainConfig(algo="bc").to_json(), "lam": [1.0]})
