"""Experts of poil's own: online RL on the shared networks, and export to the expert format."""
