"""Frames per second of ``poil eval --video`` (``poil.evaluate.video.record``) at two frame
sizes, on Hopper with a policy that holds still (the rendering, not the policy, is measured):

    python benchmarks/video_rate.py [--frames 100]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from poil.evaluate.video import use_offscreen_gl


class StillPolicy:
    """Zero actions: the episode runs its course, as a policy's would."""

    def act(self, obs, deterministic=True, seed=None):
        return np.zeros(3, np.float32)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=100)
    args = parser.parse_args()
    use_offscreen_gl()  # before MuJoCo is imported
    from poil.envs.tasks import get_task
    from poil.evaluate.video import record

    task = get_task("hopper")
    with tempfile.TemporaryDirectory() as tmp:
        for size in ((320, 240), (480, 360)):
            t0 = time.perf_counter()
            info = record(
                StillPolicy(), task, Path(tmp) / "v.mp4", size=size, max_steps=args.frames - 1
            )
            rate = info["frames"] / (time.perf_counter() - t0)
            print(f"{size[0]}x{size[1]}: {info['frames']} frames, {rate:.1f} frames/s")


if __name__ == "__main__":
    main()
