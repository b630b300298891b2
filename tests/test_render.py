"""Rendering: rgb_array frames, GIF export, RecordVideo; pybullet connections."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from extras import require

import dual_retrieval_env  # noqa: F401
from dual_retrieval_env.render import record_episode_gif, save_png
from dual_retrieval_env.sim.bullet import open_connections


def first_valid(obs, info):
    return int(np.flatnonzero(info["action_mask"])[0])


@pytest.mark.parametrize("motion", ["geometric", "planned"])
def test_rgb_array_frame(motion, tmp_path):
    env = gym.make("DualRetrieval-v0", n_objects=6, motion=motion, render_mode="rgb_array", render_size=(320, 240))
    try:
        env.reset(seed=0)
        frame = env.render()
        assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
        assert frame.std() > 10, "the frame shows a scene, not a blank image"
        red = (frame[..., 0] > 150) & (frame[..., 1] < 80) & (frame[..., 2] < 80)
        assert red.sum() > 20, "the red target is visible"
        save_png(frame, tmp_path / "f.png")
        assert (tmp_path / "f.png").stat().st_size > 1000
    finally:
        env.close()


def test_render_without_mode_returns_none():
    env = gym.make("DualRetrieval-v0", n_objects=5, motion="geometric")
    env.reset(seed=0)
    assert env.render() is None
    env.close()


def test_episode_gif(tmp_path):
    env = gym.make("DualRetrieval-v0", n_objects=5, motion="geometric", render_mode="rgb_array", render_size=(160, 120))
    try:
        metrics = record_episode_gif(env, first_valid, tmp_path / "ep.gif", seed=1)
    finally:
        env.close()
    from PIL import Image

    gif = Image.open(tmp_path / "ep.gif")
    assert gif.n_frames == metrics["relocated"] + metrics["replans"] + 1


def test_record_video_wrapper(tmp_path):
    require("moviepy", "test")
    from gymnasium.wrappers import RecordVideo

    base = gym.make(
        "DualRetrieval-v0", n_objects=5, motion="geometric", render_mode="rgb_array", render_size=(160, 120)
    )
    env = RecordVideo(base, str(tmp_path), episode_trigger=lambda e: True, disable_logger=True)
    obs, info = env.reset(seed=0)
    done = False
    while not done:
        obs, _, term, trunc, info = env.step(first_valid(obs, info))
        done = term or trunc
    env.close()
    videos = list(tmp_path.glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 0


def test_make_close_cycles_leave_no_connection():
    before = set(open_connections())
    for k in range(200):
        # Every 20th cycle opens a real pybullet client (planned mode).
        motion = "planned" if k % 20 == 0 else "geometric"
        env = gym.make("DualRetrieval-v0", n_objects=5, motion=motion)
        env.reset(seed=k)
        env.close()
    assert set(open_connections()) == before


HEADLESS_SCRIPT = """
import warnings, gymnasium as gym, dual_retrieval_env
from gymnasium.utils.env_checker import check_env
from dual_retrieval_env.sim.client import Sim
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    env = gym.make("DualRetrieval-v0", n_objects=5, motion="geometric", render_mode="human")
    env.reset(seed=0)
    assert env.render() is None
    env.close()
assert any("DISPLAY" in str(w.message) for w in caught), [str(w.message) for w in caught]
try:
    Sim(gui=True)
except RuntimeError as e:
    assert "DISPLAY" in str(e), e
else:
    raise AssertionError("Sim(gui=True) opened without a display")
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    check_env(gym.make("DualRetrieval-v0", n_objects=5, motion="geometric").unwrapped)
print("HEADLESS-OK")
"""


def test_human_mode_without_display_warns_and_check_env_survives():
    """Without DISPLAY the GUI connect would exit the process with status 1: it must not."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    run = subprocess.run([sys.executable, "-c", HEADLESS_SCRIPT], env=env, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "HEADLESS-OK" in run.stdout


def test_cameras_differ_and_bad_camera_raises():
    frames = {}
    for camera in ("front", "top", "side"):
        env = gym.make(
            "DualRetrieval-v0",
            n_objects=6,
            motion="geometric",
            render_mode="rgb_array",
            render_size=(160, 120),
            camera=camera,
        )
        try:
            env.reset(seed=0)
            frames[camera] = env.render().astype(int)
        finally:
            env.close()
    for a, b in (("front", "top"), ("front", "side"), ("top", "side")):
        assert np.abs(frames[a] - frames[b]).mean() > 10, f"{a} and {b} give the same image"
    with pytest.raises(ValueError, match="camera"):
        gym.make("DualRetrieval-v0", n_objects=6, motion="geometric", camera="back")
