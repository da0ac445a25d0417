"""The CPU device count: set once before JAX starts (conftest asks for 2)."""

import warnings

import jax
import pytest

from poil.devices import ENV_VAR, configure_cpu


def test_count_is_validated_and_late_changes_warn(monkeypatch):
    with pytest.raises(ValueError, match="at least 1"):
        configure_cpu(0)
    jax.numpy.zeros(1)  # the backend exists from here on
    assert jax.local_device_count() == 2
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert configure_cpu(2) == 2  # already so: nothing to say
    with pytest.warns(UserWarning, match="cannot set the CPU device count to 3"):
        configure_cpu(3)
    monkeypatch.setenv(ENV_VAR, "2")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert configure_cpu() == 2
