"""TensorBoard and W&B sinks (``poil.training.sinks``) hold the scalars of metrics.jsonl."""

from __future__ import annotations

import csv
import importlib.util
import json
import struct
from pathlib import Path

import numpy as np
import pytest

from poil.training.run import train
from poil.training.sinks import tag
from tests.pendulum import tiny_config


def read_events(directory: Path) -> dict[str, dict[int, float]]:
    """tag -> step -> value of every scalar in a directory's TFRecord event files (each record:
    length u64, its crc u32, the Event proto, its crc u32)."""
    from tensorboardX.proto import event_pb2

    out: dict[str, dict[int, float]] = {}
    for file in sorted(directory.glob("events.out.tfevents.*")):
        data = file.read_bytes()
        i = 0
        while i < len(data):
            (n,) = struct.unpack("<Q", data[i : i + 8])
            event = event_pb2.Event.FromString(data[i + 12 : i + 12 + n])
            i += 12 + n + 4
            for value in event.summary.value:
                out.setdefault(value.tag, {})[event.step] = value.simple_value
    return out


def test_tensorboard_events_hold_the_metrics(demo_path, tmp_path):
    run = tmp_path / "run"
    train(tiny_config(demo_path, steps=60, eval_every=20), run, progress=False, log="tensorboard")
    rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    evals = list(csv.DictReader((run / "eval.csv").read_text().splitlines()))
    for member in (0, 1):
        events = read_events(run / "tensorboard" / f"member_{member}")
        mine = [r for r in rows if r["member"] == member]
        for name in ("loss", "preference_accuracy", "logp_expert", "log_std"):
            assert events[tag(name, "poil")] == pytest.approx({r["step"]: r[name] for r in mine})
        returns = {
            s: np.mean(
                [
                    float(r["return"])
                    for r in evals
                    if int(r["member"]) == member and int(r["step"]) == s
                ]
            )
            for s in (20, 40, 60)
        }
        assert events["eval/return"] == pytest.approx(returns)
    assert tag("preference_accuracy", "poil") == "pref/accuracy"
    assert tag("loss", "poil") == "loss/total"


def read_wandb_history(path: Path) -> dict[str, dict[int, float]]:
    """tag -> {step: value} from an offline run's ``.wandb`` file: W&B's 7-byte header, then
    LevelDB's log format (32 KiB blocks of records, each a CRC, a length and a fragment type)
    holding one ``Record`` protobuf each, of which the history ones carry the scalars."""
    from wandb.proto import wandb_internal_pb2

    data, pos, parts, out = path.read_bytes(), 7, b"", {}
    while pos + 7 <= len(data):
        if (left := 32768 - pos % 32768) < 7:  # a block's tail too short for a header
            pos += left
            continue
        _crc, length, kind = struct.unpack("<IHB", data[pos : pos + 7])
        parts += data[pos + 7 : pos + 7 + length]
        pos += 7 + length
        if kind not in (1, 4):  # a record's first or middle fragment (or padding)
            continue
        record = wandb_internal_pb2.Record.FromString(parts)
        parts = b""
        if record.WhichOneof("record_type") == "history":
            items = {
                i.key or "/".join(i.nested_key): json.loads(i.value_json)
                for i in record.history.item
            }
            step = record.history.step.num if record.history.HasField("step") else items["_step"]
            for key, value in items.items():
                if not key.startswith("_"):
                    out.setdefault(key, {})[int(step)] = value
    return out


def test_wandb_runs_offline_and_holds_the_metrics(demo_path, tmp_path, monkeypatch):
    pytest.importorskip("wandb")
    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.setenv("WANDB_SILENT", "true")
    run = tmp_path / "run"
    train(tiny_config(demo_path, steps=40, eval_every=20), run, progress=False, log="wandb")
    (offline,) = (run / "wandb").glob("offline-run-*")
    (events_file,) = offline.glob("*.wandb")
    history = read_wandb_history(events_file)
    rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    evals = list(csv.DictReader((run / "eval.csv").read_text().splitlines()))
    for member in (0, 1):
        mine = [r for r in rows if r["member"] == member]
        for name in ("loss", "preference_accuracy", "logp_expert", "log_std"):
            got = history[f"member_{member}/{tag(name, 'poil')}"]
            assert got == pytest.approx({r["step"]: r[name] for r in mine})
        returns = {
            s: np.mean(
                [
                    float(r["return"])
                    for r in evals
                    if int(r["member"]) == member and int(r["step"]) == s
                ]
            )
            for s in (20, 40)
        }
        assert history[f"member_{member}/eval/return"] == pytest.approx(returns)


def all_events(directory: Path) -> list[tuple[str, int, float]]:
    """Every scalar point in a directory's event files, repeats included, sorted."""
    from tensorboardX.proto import event_pb2

    out = []
    for file in sorted(directory.glob("events.out.tfevents.*")):
        data, i = file.read_bytes(), 0
        while i < len(data):
            (n,) = struct.unpack("<Q", data[i : i + 8])
            event = event_pb2.Event.FromString(data[i + 12 : i + 12 + n])
            i += 12 + n + 4
            out += [(v.tag, event.step, v.simple_value) for v in event.summary.value]
    return sorted(out)


def tensorboard_scalars(directory: Path) -> dict[str, list[tuple[int, float]]]:
    """tag -> [(step, value)] as TensorBoard itself shows them (its EventAccumulator, which
    drops points on a restart marker or a step out of order)."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(directory), size_guidance={"scalars": 0})
    acc.Reload()
    return {t: [(e.step, e.value) for e in acc.Scalars(t)] for t in acc.Tags()["scalars"]}


@pytest.mark.parametrize("stop", ["stop_after", "killed"])
def test_a_resumed_runs_tensorboard_events_equal_an_uninterrupted_runs(
    demo_path, tmp_path, monkeypatch, stop
):
    """Stopped at its checkpoint (``stop_after``, step 40), or killed in the chunk to step 80
    after the chunk to 60 was logged but not checkpointed (the resumed process redoes it):
    either way the resumed run's events hold each (tag, step) once, with the uninterrupted
    run's value, and TensorBoard shows every one of them."""
    import poil.training.run as run_module

    cfg = tiny_config(demo_path, steps=80, eval_every=40)  # chunks end at 20, 40, 60, 80
    train(cfg, tmp_path / "full", progress=False, log="tensorboard")
    if stop == "stop_after":
        assert (
            train(cfg, tmp_path / "cut", progress=False, log="tensorboard", stop_after=40) is None
        )
    else:
        real, calls = run_module._run_chunk, []

        def killed_at_the_fourth_chunk(*args):
            calls.append(1)
            if len(calls) == 4:
                raise RuntimeError("killed")
            return real(*args)

        monkeypatch.setattr(run_module, "_run_chunk", killed_at_the_fourth_chunk)
        with pytest.raises(RuntimeError, match="killed"):
            train(cfg, tmp_path / "cut", progress=False, log="tensorboard")
        monkeypatch.setattr(run_module, "_run_chunk", real)
        assert max(s for _, s, _ in all_events(tmp_path / "cut/tensorboard/member_0")) == 60
    train(cfg, tmp_path / "cut", progress=False, log="tensorboard", resume=True)
    for member in (0, 1):
        full = tmp_path / "full" / "tensorboard" / f"member_{member}"
        cut = tmp_path / "cut" / "tensorboard" / f"member_{member}"
        assert all_events(cut) == all_events(full)
        assert {s for _, s, _ in all_events(full)} == {20, 40, 60, 80}
    if importlib.util.find_spec("tensorboard") is not None:
        for member in (0, 1):
            full = tensorboard_scalars(tmp_path / "full" / "tensorboard" / f"member_{member}")
            cut = tensorboard_scalars(tmp_path / "cut" / "tensorboard" / f"member_{member}")
            assert cut == full and full["eval/return"][0][0] == 40
            assert [s for s, _ in full[tag("loss", "poil")]] == [20, 40, 60, 80]


def test_tags_name_what_each_algorithms_metrics_are(tmp_path):
    """BC's log-likelihood of the expert's actions is BC's, not a preference's: ``pref/`` only
    for the preference losses (those of poil.algos.poil and poil.algos.preference)."""
    from poil.algos import REGISTRY
    from poil.training.sinks import PREFERENCE_LOSSES, Sinks

    preference_modules = ("poil.algos.poil", "poil.algos.preference")
    assert set(PREFERENCE_LOSSES) == {
        name for name, a in REGISTRY.items() if a.update.__module__ in preference_modules
    }
    for algo in REGISTRY:
        assert tag("loss", algo) == "loss/total" and tag("log_std", algo) == "policy/log_std"
        family = "pref" if algo in PREFERENCE_LOSSES else None
        assert tag("logp_expert", algo).startswith("pref/") == (family == "pref")
    assert tag("logp_expert", "bc") == tag("logp_expert", "bc_ent") == "bc/logp_expert"
    assert tag("entropy", "bc_ent") == "bc/entropy"
    assert tag("logp_expert", "odice") == "odice/logp_expert"
    assert tag("logp_expert", "poil") == "pref/logp_expert"
    assert tag("preference_accuracy", "dpo") == "pref/accuracy"

    row = {"step": 20, "member": 0, "loss": 1.5, "logp_expert": -2.0, "log_std": -0.5}
    sinks = Sinks("tensorboard", tmp_path, 1, {"algo": "bc"})  # the run's config names it
    sinks.metrics(row)
    sinks.close()
    events = read_events(tmp_path / "tensorboard" / "member_0")
    assert events == {
        "loss/total": {20: 1.5},
        "bc/logp_expert": {20: -2.0},
        "policy/log_std": {20: -0.5},
    }
