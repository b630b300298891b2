"""The corridor bands of ``ArmGeometry``, re-derived from the Panda's collision meshes.

Puts one Panda in side-grasp poses (hand horizontal, approaching +y, fingers
closing along x) at a few points of the shelf, and reads each link's collision
bounds (pybullet's world AABBs, exact for the hand and fingers, which are axis-aligned
in these poses) relative to the grasp point, from the mesh vertices themselves. Prints them beside the values
:class:`dual_retrieval_env.tgraph.corridor.ArmGeometry` uses.

    python benchmarks/arm_bands.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dual_retrieval_env.motion import robots as rb
from dual_retrieval_env.motion.robots import Panda
from dual_retrieval_env.sim.client import Sim
from dual_retrieval_env.tgraph.corridor import DEFAULT_GEOMETRY as G
from dual_retrieval_env.world.scene import Scene, SceneObject, Shelf

POINTS = (
    (0.0, 0.15, 0.19),
    (0.0, 0.30, 0.19),
    (0.0, 0.45, 0.19),
    (0.0, 0.30, 0.155),
    (0.0, 0.30, 0.225),
    (0.3, 0.30, 0.19),
    (-0.3, 0.30, 0.19),
    (0.3, 0.45, 0.19),
)


#: pybullet link index (= its joint index) -> collision mesh.
MESHES = {8: "hand", 9: "finger", 10: "finger", 4: "link5", 5: "link6", 6: "link7"}


def mesh_vertices(name: str) -> np.ndarray:
    """(V, 3) vertices of a collision mesh of ``franka_panda`` in its link frame."""
    import pybullet_data

    path = Path(pybullet_data.getDataPath()) / "franka_panda" / "meshes" / "collision" / f"{name}.obj"
    return np.array(
        [[float(v) for v in line.split()[1:4]] for line in path.read_text().splitlines() if line.startswith("v ")]
    )


def link_points(sim: Sim, body: int, link: int) -> np.ndarray:
    """World positions of a link's collision-mesh vertices (the right finger's mesh is turned 180 deg)."""
    pos, quat = sim._p.getLinkState(body, link, computeForwardKinematics=True)[4:6]
    rot = np.asarray(sim._p.getMatrixFromQuaternion(quat)).reshape(3, 3)
    v = mesh_vertices(MESHES[link])
    if link == 10:
        v = v * np.array([-1.0, -1.0, 1.0])
    return v @ rot.T + np.asarray(pos)


def link_bounds(sim: Sim, body: int, link: int) -> tuple[np.ndarray, np.ndarray]:
    pts = link_points(sim, body, link)
    return pts.min(axis=0), pts.max(axis=0)


def main() -> None:
    shelf = Shelf()
    scene = Scene(shelf, ((0.0, -0.30),), (SceneObject(0.5, 0.45, 0.02, 0.1),), 0)
    rows = []
    with Sim(shelf) as sim:
        sim.set_scene(scene)
        arm = Panda(sim, 0, (0.0, -0.30))
        arm.set_fingers(0.04)
        for x, y, z in POINTS:
            pos, quat = np.array([x, y, z]), rb.side_grasp_quat((0.0, 1.0))
            q = arm.ik(pos, quat)
            if q is None:
                continue
            arm.set_q(q)
            g = arm.ee_position()
            hand_lo, hand_hi = link_bounds(sim, arm.body, rb.HAND_LINK)
            fing = [link_bounds(sim, arm.body, j) for j in rb.FINGER_JOINTS]
            # The wrist (link 6) and forearm (link 5) hang up to 0.17 m below the grasp
            # axis, so they meet any obstacle; link 7 (the flange) stays within the
            # hand's height and width, so the hand band covers it.
            l6, l5, l7 = (link_points(sim, arm.body, j) for j in (5, 4, 6))
            rows.append(
                {
                    "hand_half_width": max(g[0] - hand_lo[0], hand_hi[0] - g[0]),
                    "finger_reach (hand face behind grasp)": g[1] - hand_hi[1],
                    "finger_tip (past grasp)": max(f[1][1] for f in fing) - g[1],
                    "finger_width (open, one finger)": fing[0][1][0] - fing[0][0][0],
                    "wrist_drop (hand below grasp)": g[2] - hand_lo[2],
                    "hand back end behind grasp": g[1] - hand_lo[1],
                    "wrist_setback (link 6 front behind grasp)": g[1] - l6[:, 1].max(),
                    "wrist_half_width (link 6, across)": np.abs(l6[:, 0] - g[0]).max(),
                    "link 6 lowest below grasp": g[2] - l6[:, 2].min(),
                    "link 5 (forearm) half-width, across": np.abs(l5[:, 0] - g[0]).max(),
                    "link 7 (flange) half-width / below grasp": max(
                        np.abs(l7[:, 0] - g[0]).max(), g[2] - l7[:, 2].min()
                    ),
                }
            )
    used = {
        "hand_half_width": G.hand_half_width,
        "finger_reach (hand face behind grasp)": G.finger_reach,
        "finger_tip (past grasp)": G.finger_tip,
        "finger_width (open, one finger)": G.finger_width,
        "wrist_drop (hand below grasp)": G.wrist_drop,
        "wrist_setback (link 6 front behind grasp)": G.wrist_setback,
        "wrist_half_width (link 6, across)": G.wrist_half_width,
    }
    print(f"{len(rows)} side-grasp poses, approach +y; metres")
    print("| quantity | measured (min .. max) | ArmGeometry |\n|---|---|---|")
    for k in rows[0]:
        v = [r[k] for r in rows]
        print(f"| {k} | {min(v):.3f} .. {max(v):.3f} | {used.get(k, '-')} |")


if __name__ == "__main__":
    main()
