"""Film a policy: MP4 files of its episodes, rendered offscreen by MuJoCo.

``MUJOCO_GL`` must be chosen before MuJoCo is first imported: :func:`use_offscreen_gl` sets
``egl`` (headless, no display needed) unless the user chose one. Frames are written with
imageio's ffmpeg plugin (``pip install 'poil[video]'``).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from poil.validation import ConfigError

FPS_DEFAULT = 30


def use_offscreen_gl() -> None:
    os.environ.setdefault("MUJOCO_GL", "egl")


def check_video() -> None:
    import importlib.util

    for package in ("imageio", "imageio_ffmpeg"):
        if importlib.util.find_spec(package) is None:
            raise ConfigError(f"--video: needs {package} (pip install 'poil[video]')")


GL_BACKENDS = ("egl", "osmesa", "glfw")
"""The values of ``MUJOCO_GL`` MuJoCo renders with: a headless GPU or Mesa's EGL, Mesa's
software OSMesa (libOSMesa installed), a window system (a display)."""
VIDEO_SIZE = (320, 240)
"""The default frame size: smaller frames render faster in software, though not in proportion
to their pixels (docs/usage.md, "A trained policy is yours", has the frame rates measured)."""


def record(
    policy: Any,
    task: Any,
    out: str | Path,
    episodes: int = 1,
    seed: int = 10_000,
    deterministic: bool = True,
    size: tuple[int, int] = VIDEO_SIZE,
    max_steps: int | None = None,
    progress: bool = False,
) -> dict[str, Any]:
    """Roll ``policy`` (a :class:`poil.policy.Policy`) out for ``episodes`` episodes (episode
    ``e`` resets with ``seed + e``; at most ``max_steps`` steps each, when given) and write
    them, one after another, to the MP4 ``out``, with a progress bar of frames (their rate and
    the time left) when ``progress``. Returns the file, its frame count and size, and each
    episode's return (over the steps filmed)."""
    import warnings

    import imageio.v2 as imageio
    from tqdm.auto import tqdm

    width, height = size
    env = task.make_env(render_mode="rgb_array", width=width, height=height)
    fps = int(env.metadata.get("render_fps") or FPS_DEFAULT)
    limit = max_steps or (env.spec.max_episode_steps if env.spec else None)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    returns, frames = [], 0
    try:
        first = _first_frame(env, seed)
    except ConfigError:
        env.close()
        raise
    bar = tqdm(
        total=None if limit is None else episodes * (limit + 1),
        disable=not progress,
        unit="frame",
        desc=out.name,
        dynamic_ncols=True,
    )

    def frame() -> np.ndarray:
        bar.update()
        return np.asarray(env.render())

    try:
        with warnings.catch_warnings():  # ffmpeg starts by fork + exec, harmless beside JAX
            warnings.filterwarnings("ignore", message=r"os\.fork\(\) was called")
            with imageio.get_writer(out, fps=fps, codec="libx264", macro_block_size=8) as writer:
                for e in range(episodes):
                    obs, _ = env.reset(seed=seed + e)
                    writer.append_data(first if e == 0 else frame())
                    bar.update(e == 0)
                    frames += 1
                    total, done, t = 0.0, False, 0
                    while not done and (max_steps is None or t < max_steps):
                        t += 1
                        action = policy.act(obs, deterministic=deterministic, seed=None)
                        obs, reward, terminated, truncated, _ = env.step(action)
                        total += float(reward)
                        writer.append_data(frame())
                        frames += 1
                        done = terminated or truncated
                    returns.append(total)
    finally:
        bar.close()
        env.close()
    return {
        "file": str(out),
        "frames": frames,
        "width": width,
        "height": height,
        "fps": fps,
        "returns": returns,
    }


def _first_frame(env: Any, seed: int) -> np.ndarray:
    """The first episode's first frame, or one line naming ``MUJOCO_GL`` when MuJoCo cannot
    render with it (a missing library, no display) instead of OpenGL's traceback."""
    env.reset(seed=seed)
    try:
        return np.asarray(env.render())
    except Exception as e:  # OpenGL's errors have no common base
        import sys

        # The half-made context's finalisers fail as well, later: the line below says it all.
        sys.unraisablehook = lambda _: None
        chosen = os.environ.get("MUJOCO_GL", "unset")
        others = ", ".join(b for b in GL_BACKENDS if b != chosen)
        raise ConfigError(
            f"--video: MuJoCo cannot render with MUJOCO_GL={chosen} ({type(e).__name__}); "
            f"set MUJOCO_GL to another that this machine has: {others} (headless: egl)"
        ) from e
