"""poil: Preference Optimization for Imitation Learning, and its baselines, in JAX."""

__version__ = "0.1.0"
