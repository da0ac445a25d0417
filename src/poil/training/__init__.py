"""The fused training loop, the member axis and checkpoints."""
