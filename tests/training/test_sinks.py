"""TensorBoard and W&B sinks (``poil.training.sinks``) hold the scalars of metrics.jsonl."""

from __future__ import annotations

import csv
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
            assert events[tag(name)] == pytest.approx({r["step"]: r[name] for r in mine})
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
    assert tag("preference_accuracy") == "pref/accuracy" and tag("loss") == "loss/total"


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
            got = history[f"member_{member}/{tag(name)}"]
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
