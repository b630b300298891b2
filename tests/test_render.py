"""Rendering: rgb_array frames, GIF export, RecordVideo; pybullet connections."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from extras import require

import dual_retrieval_env  # noqa: F401
from dual_retrieval_env.render import record_episode_gif, save_png
from dual_retrieval_env.sim import open_connections


def first_valid(obs, info):
    return int(np.flatnonzero(info["action_mask"])[0])


@pytest.mark.parametrize("motion", ["tgraph", "planned"])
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
    env = gym.make("DualRetrieval-v0", n_objects=5, motion="tgraph")
    env.reset(seed=0)
    assert env.render() is None
    env.close()


def test_episode_gif(tmp_path):
    env = gym.make("DualRetrieval-v0", n_objects=5, motion="tgraph", render_mode="rgb_array", render_size=(160, 120))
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

    base = gym.make("DualRetrieval-v0", n_objects=5, motion="tgraph", render_mode="rgb_array", render_size=(160, 120))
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
        motion = "planned" if k % 20 == 0 else "tgraph"
        env = gym.make("DualRetrieval-v0", n_objects=5, motion=motion)
        env.reset(seed=k)
        env.close()
    assert set(open_connections()) == before
