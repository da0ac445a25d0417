"""A config under a reading of what the paper leaves unstated (``poil train --reading``,
``poil.train(reading=...)``): the training fields the reading stands for."""

from __future__ import annotations

import dataclasses

from poil.training.config import TrainConfig
from poil.validation import ConfigError, flag, setting


def with_reading(cfg: TrainConfig, reading: str | None) -> TrainConfig:
    """``cfg`` with the fields ``reading`` stands for (``poil.reproduce.readings``); a field
    the user set to another value than the reading's is refused, not overridden."""
    if reading is None:
        return cfg
    # The readings are defined with the study that screens them; imported only when asked for.
    from poil.reproduce.readings import reading_fields

    fields = reading_fields(reading, cfg.params.option_names())
    defaults = TrainConfig(algo=cfg.algo)
    settings = {k: v for k, v in fields.items() if k in defaults.settings()}
    own = {cfg.params.own_name(k): v for k, v in fields.items() if k not in settings}
    given = [(n, getattr(cfg, n), getattr(defaults, n), v) for n, v in settings.items()]
    given += [(n, getattr(cfg.params, n), None, v) for n, v in own.items()]
    for name, value, default, wanted in given:
        if value not in (wanted, default):
            raise ConfigError(
                f"{setting(name, _shown(value))}: {setting('reading', reading)} sets "
                f"{setting(name, _shown(wanted))} (leave it out, or drop {flag('reading')})"
            )
    return dataclasses.replace(cfg, **settings, params=dataclasses.replace(cfg.params, **own))


def _shown(value: object) -> str:
    return " ".join(f"{v:g}" for v in value) if isinstance(value, tuple) else f"{value}"
