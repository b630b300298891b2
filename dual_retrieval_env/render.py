"""Saving rendered frames: PNG stills and episode GIFs (matplotlib / Pillow).

Works with any ``rgb_array`` frame of the env, and beside
``gymnasium.wrappers.RecordVideo`` (which needs moviepy) for users who want MP4.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from dual_retrieval_env.episode import play_episode


def save_png(frame: np.ndarray, path: str | Path) -> None:
    """Write one (H, W, 3) uint8 frame as PNG."""
    import matplotlib.image

    if frame is None:
        raise ValueError("no frame: make the env with render_mode='rgb_array'")
    matplotlib.image.imsave(path, np.asarray(frame, dtype=np.uint8))


def save_gif(frames: Sequence[np.ndarray], path: str | Path, fps: int = 2) -> None:
    """Write frames as an animated GIF (Pillow ships with matplotlib)."""
    from PIL import Image

    if not frames:
        raise ValueError("no frames to save")
    images = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)


def record_episode_gif(env, policy: Callable, path: str | Path, seed: int | None = None, fps: int = 2) -> dict:
    """Run one episode with ``policy(obs, info) -> action`` and save it as a GIF.

    The episode is played by :func:`dual_retrieval_env.episode.play_episode` (a
    policy with ``reset(seed=...)`` is reseeded with ``seed`` first).

    Args:
        env: A ``DualRetrieval-v0`` env made with ``render_mode="rgb_array"``.
        policy: A callable policy (e.g. from ``baselines.make_policy``).
        path: Where to write the GIF.
        seed: Reset seed.
        fps: Frames per second of the GIF.

    Returns:
        The episode's ``info["metrics"]``.
    """
    frames: list[np.ndarray] = []
    log = play_episode(env, policy, seed, on_step=lambda: frames.append(env.render()))
    save_gif(frames, path, fps)
    return log.metrics


def record_physics_gif(
    env, policy: Callable, path: str | Path, seed: int | None = None, every: float = 0.5, fps: int = 4
) -> dict:
    """Run one ``motion="physics"`` episode and save what the simulation did as a GIF.

    Frames are taken during execution, every ``every`` simulated seconds (so the
    GIF plays ``every * fps`` times faster than real time), plus one after the reset.

    Args:
        env: A ``DualRetrieval-v0`` env made with ``motion="physics"`` and ``render_mode="rgb_array"``.
        policy: A callable policy.
        path: Where to write the GIF.
        seed: Reset seed.
        every: Simulated seconds between frames.
        fps: Frames per second of the GIF.

    Returns:
        The episode's ``info["metrics"]``.

    Raises:
        ValueError: If the env is not in physics mode.
    """
    base = env.unwrapped
    if base.motion != "physics":
        raise ValueError(f"record_physics_gif needs motion='physics', the env has motion={base.motion!r}")
    frames: list[np.ndarray] = []
    due = [0.0]

    def tick(t: float) -> None:
        if t >= due[0]:
            frames.append(base._executor.view.frame())
            due[0] = t + every

    def hook() -> None:  # after the reset the executor exists: watch its steps
        if not frames:
            frames.append(env.render())
        base._executor.dynamics.on_tick = tick

    try:
        log = play_episode(env, policy, seed, on_step=hook)
    finally:
        if base._executor is not None:
            base._executor.dynamics.on_tick = None
    frames.append(env.render())
    save_gif(frames, path, fps)
    return log.metrics
