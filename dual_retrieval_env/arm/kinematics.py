"""Forward kinematics of the Franka Panda in numpy, and its lower links as points.

Pure numpy: the T-graph uses it to see where the forearm and wrist are when the
hand holds a grasp (:func:`dual_retrieval_env.arm.footprint.arm_points`),
without a simulator. The joint origins are ``franka_panda/panda.urdf``'s (the model
the motion layer loads into pybullet); ``tests/test_kinematics.py`` checks the frames
against pybullet's on random configurations.

Frames: :func:`link_frames` gives the URDF frame of each arm link (pybullet link
``i`` is the child of joint ``i``) in the robot's base frame; :data:`BASE_ROTATION`
turns the base frame to the world's (the base faces +y, ``robots.Panda``).

Points: :func:`link_points` samples each link's collision mesh (the convex hull
pybullet collides) down to ``POINTS_PER_LINK`` vertices by farthest-point sampling,
so that the samples spread over the whole surface. The meshes are read from
``pybullet_data`` (data files only; this module never imports pybullet).
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

__all__ = [
    "BASE_ROTATION",
    "COLLISION_MESHES",
    "FIXED_FRAMES",
    "FOOTPRINT_LINKS",
    "ORIGIN_FRAMES",
    "POINTS_PER_LINK",
    "all_link_frames",
    "link_frames",
    "link_points",
    "mesh_vertices",
]

#: (xyz, roll) of joints 1-7's origins in their parent frames (every joint axis is z,
#: every origin's pitch and yaw are 0).
_ORIGINS = (
    ((0.0, 0.0, 0.333), 0.0),
    ((0.0, 0.0, 0.0), -np.pi / 2),
    ((0.0, -0.316, 0.0), np.pi / 2),
    ((0.0825, 0.0, 0.0), np.pi / 2),
    ((-0.0825, 0.384, 0.0), -np.pi / 2),
    ((0.0, 0.0, 0.0), np.pi / 2),
    ((0.088, 0.0, 0.0), np.pi / 2),
)

#: Base frame -> world: the base's local x points along world +y.
BASE_ROTATION = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])

#: pybullet link index -> collision mesh, for the links behind the hand whose place
#: depends on the arm's posture: the forearm (link 5), wrist (6) and flange (7). The
#: elbow (link 4) stays well above every object in side grasps.
FOOTPRINT_LINKS = {4: "link5", 5: "link6", 6: "link7"}

#: Surface samples kept per link (farthest-point sampling of the mesh's vertices).
POINTS_PER_LINK = 48


def _origin(xyz: tuple[float, float, float], roll: float) -> np.ndarray:
    t = np.eye(4)
    c, s = np.cos(roll), np.sin(roll)
    t[:3, :3] = [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]
    t[:3, 3] = xyz
    return t


_ORIGIN_T = np.stack([_origin(xyz, roll) for xyz, roll in _ORIGINS])


def link_frames(q: np.ndarray) -> np.ndarray:
    """(..., 7, 4, 4) base-frame poses of links 0-6 (panda_link1-7) at joints ``q`` (..., 7)."""
    q = np.asarray(q, dtype=float)
    c, s = np.cos(q), np.sin(q)
    rot = np.zeros(q.shape + (4, 4))
    rot[..., 0, 0], rot[..., 0, 1], rot[..., 1, 0], rot[..., 1, 1] = c, -s, s, c
    rot[..., 2, 2] = rot[..., 3, 3] = 1.0
    out = np.empty(q.shape[:-1] + (7, 4, 4))
    t = np.broadcast_to(np.eye(4), q.shape[:-1] + (4, 4))
    for i in range(7):
        t = t @ _ORIGIN_T[i] @ rot[..., i, :, :]
        out[..., i, :, :] = t
    return out


#: The fixed frames after joint 7: flange (panda_link8) 0.107 m along z, then the hand
#: turned -45 deg about z; the fingers 0.0584 m in front of the hand, sliding along
#: its +y (left) and -y (right) by the finger travel; the grasp frame 0.105 m in front.
_FLANGE = 0.107
_HAND_YAW = -np.pi / 4
_FINGER_Z = 0.0584
_GRASP_Z = 0.105

#: pybullet link index (-1 = the base) -> (collision mesh, its yaw in the link frame)
#: of every arm link that collides (panda_link8 and the grasp frame have no shape; the
#: right finger's mesh is the left one's turned half a turn, as in the URDF).
COLLISION_MESHES = {
    -1: ("link0", 0.0),
    0: ("link1", 0.0),
    1: ("link2", 0.0),
    2: ("link3", 0.0),
    3: ("link4", 0.0),
    4: ("link5", 0.0),
    5: ("link6", 0.0),
    6: ("link7", 0.0),
    8: ("hand", 0.0),
    9: ("finger", 0.0),
    10: ("finger", np.pi),
}


def _rz(yaw: float, z: float = 0.0) -> np.ndarray:
    t = np.eye(4)
    c, s = np.cos(yaw), np.sin(yaw)
    t[:2, :2] = [[c, -s], [s, c]]
    t[2, 3] = z
    return t


#: Joints 1-7's origin frames (4, 4) in their parents (the compiled kinematics' input).
ORIGIN_FRAMES = _ORIGIN_T
#: The fixed frames after joint 7: flange in link 7, hand in flange, a finger's base
#: (before its travel along y) in the hand, grasp frame in the hand.
FIXED_FRAMES = np.stack([_rz(0.0, _FLANGE), _rz(_HAND_YAW), _rz(0.0, _FINGER_Z), _rz(0.0, _GRASP_Z)])


def all_link_frames(q: np.ndarray, opening: float) -> np.ndarray:
    """(..., 13, 4, 4) base-frame URDF frames of pybullet links -1..11 (row = link + 1).

    Rows 1-7 are :func:`link_frames`; row 0 is the base (identity), 8 the flange, 9 the
    hand, 10 and 11 the left and right fingers at ``opening`` (each finger's travel),
    12 the grasp frame (pybullet's ``EE_LINK`` 11).
    """
    arm = link_frames(q)
    out = np.empty(arm.shape[:-3] + (13, 4, 4))
    out[..., 0, :, :] = np.eye(4)
    out[..., 1:8, :, :] = arm
    flange, hand_in_flange, finger_base, grasp = FIXED_FRAMES
    out[..., 8, :, :] = arm[..., 6, :, :] @ flange
    hand = out[..., 8, :, :] @ hand_in_flange
    out[..., 9, :, :] = hand
    for row, sign in ((10, 1.0), (11, -1.0)):
        slide = finger_base.copy()
        slide[1, 3] = sign * opening
        out[..., row, :, :] = hand @ slide
    out[..., 12, :, :] = hand @ grasp
    return out


def mesh_vertices(name: str) -> np.ndarray:
    """(V, 3) vertices of a ``franka_panda`` collision mesh in its link frame."""
    import pybullet_data  # a data package: it gives the path, it does not load pybullet

    path = Path(pybullet_data.getDataPath()) / "franka_panda" / "meshes" / "collision" / f"{name}.obj"
    rows = [line.split()[1:4] for line in path.read_text().splitlines() if line.startswith("v ")]
    return np.array(rows, dtype=float)


def _farthest_points(v: np.ndarray, k: int) -> np.ndarray:
    """``k`` rows of ``v`` chosen greedily, each farthest from those chosen (deterministic)."""
    chosen = [int(np.argmin(v[:, 2]))]  # start at the lowest vertex: the end that meets objects
    d = np.linalg.norm(v - v[chosen[0]], axis=1)
    for _ in range(min(k, len(v)) - 1):
        chosen.append(int(np.argmax(d)))
        d = np.minimum(d, np.linalg.norm(v - v[chosen[-1]], axis=1))
    return v[chosen]


@functools.cache
def _samples() -> tuple[tuple[int, np.ndarray], ...]:
    return tuple(
        (link, _farthest_points(mesh_vertices(name), POINTS_PER_LINK)) for link, name in FOOTPRINT_LINKS.items()
    )


def link_points(q: np.ndarray) -> np.ndarray:
    """(..., P, 3) base-frame surface samples of :data:`FOOTPRINT_LINKS` at joints ``q`` (..., 7).

    P = ``len(FOOTPRINT_LINKS) * POINTS_PER_LINK``; rows are grouped by link in the
    order of :data:`FOOTPRINT_LINKS`.
    """
    frames = link_frames(q)
    parts = [
        pts @ np.swapaxes(frames[..., link, :3, :3], -1, -2) + frames[..., link, None, :3, 3]
        for link, pts in _samples()
    ]
    return np.concatenate(parts, axis=-2)
