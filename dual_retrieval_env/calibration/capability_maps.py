"""Measuring a capability map with the motion layer (needs pybullet).

``python -m dual_retrieval_env.calibration.capability_maps`` rebuilds the default layout's maps
(one per side, ``MountKey.side``) shipped in ``dual_retrieval_env/data`` (deterministic: the same IK seeds in the same
order give the same grid). :func:`build_map` is what
:func:`dual_retrieval_env.arm.capability.for_mount` calls for a layout it has no map for.

Per grid cell (base-relative x, shelf y, grasp height, yaw) one question: does the
Panda reach the horizontal side-grasp pose there, within its joint limits, without
touching the empty shelf or itself? IK (:meth:`Panda.ik`: null-space arrays over
every movable joint, rest pose = seed, then plain refinement) starts from the
previous cell's solution along y, then from the arm's planar-table seeds, so a cell
fails only when every seed fails. Cells farther than ``MAX_REACH`` from the base
axis are skipped (the Panda's reach is 0.855 m).
"""

from __future__ import annotations

import argparse
import math
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from dual_retrieval_env.arm import capability
from dual_retrieval_env.arm.capability import CapabilityMap, MountKey

#: Horizontal distance from the base axis beyond which no cell is tried (m).
MAX_REACH = 0.95
#: Width of the measuring shelf: wide enough that its side walls never meet the arm.
WIDE = 4.0
#: Base x of the measuring arm, on its side (``side * OFFSET``): a base at x = 0 would
#: have no side, and the slot pedestals stand on the outer side (``scene.outer_side``).
OFFSET = 0.5


def _empty_world(key: MountKey, robots: tuple[tuple[float, float], ...]):
    """A Sim of the wide empty shelf with one Panda per base of ``robots`` (caller closes it)."""
    from dual_retrieval_env.motion.robots import Panda
    from dual_retrieval_env.sim.client import Sim
    from dual_retrieval_env.world.scene import Scene, SceneObject, Shelf

    shelf = Shelf(WIDE, key.depth, key.height)
    # One object far beyond reach, in the far back corner away from the measured
    # side: a scene needs one, the map measures an empty shelf.
    dummy = SceneObject(-key.side * (WIDE / 2 - 0.05), key.depth - 0.05, 0.02, 0.1)
    scene = Scene(shelf, robots, (dummy,), 0)
    sim = Sim(shelf)
    sim.set_scene(scene)
    arms = [Panda(sim, r, robots[r], base_z=key.base_z) for r in range(len(robots))]
    return sim, scene, arms


def _measure(key: MountKey, dx, y, z, yaws) -> tuple[np.ndarray, np.ndarray]:
    """(pose[x, y, z, t], q[x, y, z, t, 7]) for the given yaws, in a fresh Sim of this process."""
    from dual_retrieval_env.motion import MotionPlanner
    from dual_retrieval_env.motion import robots as rb

    bx = key.side * OFFSET
    sim, scene, (arm,) = _empty_world(key, ((bx, key.base_y),))
    try:
        planner = MotionPlanner(sim, [arm])
        planner._prepare(scene)
        out = np.zeros((len(dx), len(y), len(z), len(yaws)), dtype=bool)
        sol = np.full((len(dx), len(y), len(z), len(yaws), 7), np.nan, dtype=np.float32)
        for t, a in enumerate(np.deg2rad(yaws)):
            quat = rb.side_grasp_quat((math.sin(a), math.cos(a)))
            for k, zk in enumerate(z):
                for i, xi in enumerate(dx):
                    prev = None
                    for j, yj in enumerate(y):
                        if math.hypot(xi, yj - key.base_y) > MAX_REACH:
                            continue
                        pos = np.array([bx + xi, yj, zk])
                        seeds = ([prev] if prev is not None else []) + arm.ik_seeds(pos, quat)
                        for s in seeds:
                            q = arm.ik(pos, quat, seed=s)
                            if q is not None and planner.valid(arm, q):
                                out[i, j, k, t], prev = True, q
                                sol[i, j, k, t] = q
                                break
        return out, sol
    finally:
        sim.close()


def clearance_mask(cmap: CapabilityMap, key: capability.LayoutKey) -> np.ndarray:
    """(X, Y, Z, T) bool: the arm at each capable cell's stored configuration keeps
    ``motion.MARGIN`` from every other arm at its standby pose (True where not capable)."""
    from dual_retrieval_env.motion import MARGIN

    if cmap.q is None:
        raise ValueError("the capability map stores no configurations: rebuild it")
    robots = ((key.base_x, key.mount.base_y),) + tuple(key.others)
    clear = np.ones(cmap.pose.shape, dtype=bool)
    sim, _, (arm, *others) = _empty_world(key.mount, robots)
    with sim:
        for cell in np.argwhere(cmap.pose):
            arm.set_q(cmap.q[tuple(cell)])
            if any(d < MARGIN for o in others for _, _, d in sim.closest(arm.body, o.body, MARGIN)):
                clear[tuple(cell)] = False
    return clear


def measure_clearance(scene, robot: int) -> Path:
    """Measure and cache the clearance mask of a scene's robot in its layout (needs pybullet)."""
    key = capability.layout_key(scene, robot)
    path = capability.cache_dir() / key.filename()
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, clear=clearance_mask(capability.for_mount(key.mount), key))
    capability.for_layout.cache_clear()
    return path


def build_map(
    key: MountKey,
    dx=capability.DEFAULT_DX,
    y=capability.DEFAULT_Y,
    z=capability.DEFAULT_Z,
    yaw=capability.DEFAULT_YAW,
    workers: int = 2,
) -> CapabilityMap:
    """Measure the map of a mount (see the module docs); yaws are split over workers."""
    dx, y, z, yaw = (np.asarray(a, dtype=float) for a in (dx, y, z, yaw))
    chunks = [c for c in np.array_split(np.arange(len(yaw)), max(1, workers)) if len(c)]
    if workers > 1:
        with ProcessPoolExecutor(len(chunks)) as pool:
            parts = list(
                pool.map(
                    _measure,
                    [key] * len(chunks),
                    [dx] * len(chunks),
                    [y] * len(chunks),
                    [z] * len(chunks),
                    [yaw[c] for c in chunks],
                )
            )
    else:
        parts = [_measure(key, dx, y, z, yaw[c]) for c in chunks]
    pose = np.concatenate([p for p, _ in parts], axis=3)
    q = np.concatenate([s for _, s in parts], axis=3)
    return CapabilityMap(key, dx, y, z, yaw, pose, capability.approach_from_pose(pose, dx, y, yaw), q)


def main(argv: list[str] | None = None) -> None:
    """Rebuild the shipped maps of the default layout (one per side) and its clearance masks."""
    from dual_retrieval_env.world.scene import DEFAULT_ROBOTS, Scene, SceneObject, Shelf

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--masks-only", action="store_true", help="keep the maps, recompute the clearance masks")
    args = ap.parse_args(argv)
    capability.DATA_DIR.mkdir(exist_ok=True)
    scene = Scene(Shelf(), DEFAULT_ROBOTS, (SceneObject(0.0, 0.3, 0.03, 0.2),), 0)
    wall = time.perf_counter()  # reported only
    for r in range(scene.num_robots):
        key = capability.mount(scene, r)
        path = capability.DATA_DIR / key.filename()
        start = time.perf_counter()
        if args.masks_only:
            cmap = CapabilityMap.load(path)
        else:
            cmap = build_map(key, workers=args.workers)
            cmap.save(path)
            capability.for_mount.cache_clear()
        print(
            f"robot {r} (side {key.side:+.0f}): {path.name}: pose {cmap.pose.mean():.1%} of cells, "
            f"approach {cmap.approach.mean():.1%}, {path.stat().st_size / 1024:.0f} kB, "
            f"{'loaded' if args.masks_only else 'measured'} in {(time.perf_counter() - start) / 60:.1f} min"
        )
        lk = capability.layout_key(scene, r)
        mask = clearance_mask(cmap, lk)
        np.savez_compressed(capability.DATA_DIR / lk.filename(), clear=mask)
        print(f"robot {r}: {1 - mask[cmap.pose].mean():.1%} of the capable cells touch another arm at standby")
    capability.for_layout.cache_clear()
    print(f"done in {time.perf_counter() - wall:.0f} s")


if __name__ == "__main__":
    main()
