"""Batched policy evaluation in real environments."""
