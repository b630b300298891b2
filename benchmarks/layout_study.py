"""Where should the two Pandas stand? The layout study behind the default bases.

For every candidate mount (base distance from the opening, base height) it measures
the arm's capability map, one per side (``MountKey.side``), at one grasp height (the middle of the sampled objects'),
then for every base spacing it prints the criterion of :mod:`dual_retrieval_env.calibration.layout`:
the share of the shelf floor both arms can pick, the share one arm can, the share none
can, and how far apart the arms are at standby (simulator). It looks at no policy's
result. The chosen layout has the largest share both arms pick among those that leave
at most ``MAX_NONE`` of the floor to no arm (the back corners by the side walls, where
the hand does not fit whatever the layout) and keep ``MIN_CLEARANCE`` at standby.
Single-height maps of the candidate mounts choose the mount; the mount's full map
(which stores the arm's postures, so a pose that would touch the other arm waiting
at standby is not counted) chooses the spacing.

    python benchmarks/layout_study.py                     # the default candidates
    python benchmarks/layout_study.py --mounts 0.3:0.5 --spacings 0.4 0.6

Maps already measured are read from ``--maps`` (default ``results/layout_maps``).
"""

from __future__ import annotations

import argparse
import contextlib
from pathlib import Path

import numpy as np
from tqdm import tqdm

from dual_retrieval_env import tgraph
from dual_retrieval_env.arm import capability
from dual_retrieval_env.arm.capability import CapabilityMap, MountKey
from dual_retrieval_env.calibration import capability_maps
from dual_retrieval_env.calibration.layout import floor_coverage
from dual_retrieval_env.world.scene import Scene, SceneObject, Shelf

STUDY_Z = (0.19,)
DEFAULT_MOUNTS = ("0.2:0.5", "0.3:0.5", "0.4:0.5", "0.2:0.4", "0.3:0.4", "0.4:0.4", "0.2:0.3", "0.3:0.3")
DEFAULT_SPACINGS = (0.40, 0.50, 0.60, 0.70)
#: Spots no arm can pick may be at most this share: the back corners, where the
#: 0.21 m hand cannot fit beside the side wall whatever the layout.
MAX_NONE = 0.01
#: The arms must be at least this far apart at standby (m).
MIN_CLEARANCE = 0.10


@contextlib.contextmanager
def base_height(z: float):
    """Evaluate the T-graph as if the bases stood at height ``z`` (the study only)."""
    saved = capability.BASE_Z
    capability.BASE_Z = z
    tgraph.clear_caches()
    try:
        yield
    finally:
        capability.BASE_Z = saved
        tgraph.clear_caches()


def standby_clearance(robots, base_z: float) -> float:
    """Smallest distance (m) between the two arms at standby, from the simulator."""
    from dual_retrieval_env.motion.robots import Panda
    from dual_retrieval_env.sim.client import Sim
    from dual_retrieval_env.world.scene import Scene, SceneObject

    shelf = Shelf()
    scene = Scene(shelf, robots, (SceneObject(0.0, 0.45, 0.03, 0.2),), 0)
    with Sim(shelf) as sim:
        sim.set_scene(scene)
        arms = [Panda(sim, r, robots[r], base_z=base_z) for r in range(len(robots))]
        pts = sim.closest(arms[0].body, arms[1].body, 1.0)
        return min((d for _, _, d in pts), default=1.0)


def load_or_measure(key: MountKey, folder: Path) -> CapabilityMap:
    """The study map of a mount, measured once and kept in ``folder``.

    The shipped map of the default mount is used as is: it stores the arm's postures,
    so the coverage also accounts for the other arm waiting at standby.
    """
    from dual_retrieval_env.calibration.capability_maps import build_map

    shipped = capability.DATA_DIR / key.filename()
    if shipped.exists():
        return CapabilityMap.load(shipped)
    path = folder / key.filename().replace("capability", "study")
    if path.exists():
        return CapabilityMap.load(path)
    cmap = build_map(key, z=STUDY_Z)
    folder.mkdir(parents=True, exist_ok=True)
    cmap.save(path)
    return cmap


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--mounts",
        nargs="+",
        default=list(DEFAULT_MOUNTS),
        help="FRONT:BELOW pairs: bases FRONT m in front of the opening, BELOW m under the shelf floor",
    )
    ap.add_argument("--spacings", nargs="+", type=float, default=list(DEFAULT_SPACINGS), help="distance between bases")
    ap.add_argument("--maps", type=Path, default=Path("results/layout_maps"))
    args = ap.parse_args(argv)
    shelf = Shelf()
    rows = []
    for m in tqdm(args.mounts, desc="mounts"):
        front, below = (float(v) for v in m.split(":"))
        by, bz = -front, -below
        # One map per side: the slot pedestals stand on each arm's outer side (MountKey.side).
        cmaps = [load_or_measure(MountKey(by, bz, shelf.depth, shelf.height, side), args.maps) for side in (-1.0, 1.0)]
        for cmap in cmaps:
            capability.register(cmap)
        with base_height(bz):
            for s in args.spacings:
                robots = ((-s / 2, by), (s / 2, by))
                if all(c.q is not None for c in cmaps):  # the other arm at standby, measured for this spacing
                    probe = Scene(shelf, robots, (SceneObject(0.0, 0.3, 0.03, 0.2),), 0)
                    for r in range(2):
                        capability_maps.measure_clearance(probe, r)
                cov = floor_coverage(robots, shelf)
                rows.append((by, bz, s, cov, standby_clearance(robots, bz), all(c.q is not None for c in cmaps)))
    print(f"Floor spots: centres of a 0.0325 m cylinder on a {0.025} m grid; grasp height {STUDY_Z[0]} m")
    print(
        "| base y | base z | spacing | both arms | one arm | none | standby clearance | other arm at standby checked |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for by, bz, s, cov, clear, masked in rows:
        print(
            f"| {by:+.2f} | {bz:+.2f} | {s:.2f} | {cov.both:.1%} | {cov.one:.1%} | {cov.none:.1%} | "
            f"{clear * 100:.1f} cm | {'yes' if masked else 'no'} |"
        )
    ok = [r for r in rows if r[4] >= MIN_CLEARANCE and r[3].none <= MAX_NONE]
    if not ok:
        print(f"\nno candidate leaves at most {MAX_NONE:.0%} unreachable with {MIN_CLEARANCE * 100:.0f} cm at standby")
        return
    single = max(ok, key=lambda r: r[3].both)
    print(
        f"\nbest on single-arm maps: bases at x = +-{single[2] / 2:.2f}, y = {single[0]:+.2f}, "
        f"z = {single[1]:+.2f}: both {single[3].both:.1%}"
    )
    # The mount with a full map (postures stored) is checked against the other arm at
    # standby too, which single-arm maps cannot see; its spacing is chosen on that.
    checked = [r for r in ok if r[5]]
    best = max(checked or ok, key=lambda r: r[3].both)
    by, bz, s, cov, clear, _ = best
    print(
        f"\nchosen (most floor both arms pick, at most {MAX_NONE:.0%} unreachable, arms {MIN_CLEARANCE * 100:.0f} cm "
        f"apart at standby): bases at x = +-{s / 2:.2f}, y = {by:+.2f}, z = {bz:+.2f}: both {cov.both:.1%}, "
        f"one {cov.one:.1%}, none {cov.none:.1%}, standby clearance {clear * 100:.1f} cm"
    )
    spots = np.argwhere(best[3].grid == 0)
    if len(spots):
        print(f"unreachable spots (grid indices x, y): {spots.tolist()[:12]}{' ...' if len(spots) > 12 else ''}")


if __name__ == "__main__":
    main()
