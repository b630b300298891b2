"""Where the arms stand: the criterion the default layout was chosen by (pure).

The layout decides how many allocations are free choices: an object only one arm can
pick forces the allocation, whatever the policy. So the default bases are chosen
by a criterion that looks at no policy's result, only at the geometry: the share of
the shelf floor that *both* arms can pick (in an empty shelf, by the T-graph, which
reads the arms' measured capability maps), subject to every floor spot being
pickable by at least one arm and the arms clearing each other at standby (the last
is checked with the simulator by ``benchmarks/layout_study.py``, which measures the
candidates and prints why the default won).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dual_retrieval_env import tgraph
from dual_retrieval_env.arm import capability
from dual_retrieval_env.world.scene import (
    DEFAULT_RADIUS_RANGE,
    DEFAULT_ROBOTS,
    DEFAULT_WALL_GAP,
    Scene,
    SceneObject,
    Shelf,
)

#: Grid spacing (m) of the floor spots the coverage is measured on.
COVERAGE_STEP = 0.025


@dataclass(frozen=True)
class Coverage:
    """Shares of the floor spots (object centres) by how many arms can pick there.

    Attributes:
        both: Share every arm can pick.
        one: Share exactly one arm can pick.
        none: Share no arm can pick.
        spots: Number of floor spots measured.
        grid: (X, Y) int array, how many arms can pick at each spot (-1: no spot).
    """

    both: float
    one: float
    none: float
    spots: int
    grid: np.ndarray


def floor_spots(shelf: Shelf, radius: float, step: float = COVERAGE_STEP) -> tuple[np.ndarray, np.ndarray]:
    """Grid axes (xs, ys) of the centres a cylinder of ``radius`` can stand on."""
    lo = radius + DEFAULT_WALL_GAP
    xs = np.arange(-shelf.width / 2 + lo, shelf.width / 2 - lo + 1e-9, step)
    ys = np.arange(lo, shelf.depth - lo + 1e-9, step)
    return xs, ys


def floor_coverage(
    robots: tuple[tuple[float, float], ...],
    shelf: Shelf | None = None,
    height: float = 0.215,
    radius: float | None = None,
    step: float = COVERAGE_STEP,
) -> Coverage:
    """How much of the floor each number of arms can pick, one object at a time.

    Args:
        robots: Base positions (x, y).
        shelf: The shelf (default size if None).
        height: The object's height (default: the middle of the sampled range).
        radius: The object's radius (default: the middle of the sampled range).
        step: Grid spacing of the floor spots (m).
    """
    shelf = shelf or Shelf()
    radius = float(np.mean(DEFAULT_RADIUS_RANGE)) if radius is None else radius
    xs, ys = floor_spots(shelf, radius, step)
    grid = np.zeros((len(xs), len(ys)), dtype=int)
    robots = tuple((float(x), float(y)) for x, y in robots)
    for i, x in enumerate(xs):
        for j, y in enumerate(ys):
            scene = Scene(shelf, robots, (SceneObject(float(x), float(y), radius, height),), 0)
            grid[i, j] = sum(0 in tgraph.accessible(scene, r) for r in range(len(robots)))
    n = grid.size
    both = float(np.mean(grid == len(robots)))
    none = float(np.mean(grid == 0))
    return Coverage(both, 1.0 - both - none, none, n, grid)


def default_mount(robot: int = 0) -> capability.MountKey:
    """The mount of a robot of the default layout (``DEFAULT_ROBOTS``, ``capability.BASE_Z``,
    default shelf); the two robots share it but for the side (``MountKey.side``)."""
    ys = {y for _, y in DEFAULT_ROBOTS}
    if len(ys) != 1:
        raise ValueError("the default robots must share one base y (one mount)")
    probe = Scene(Shelf(), DEFAULT_ROBOTS, (SceneObject(0.0, 0.3, 0.03, 0.2),), 0)
    return capability.mount(probe, robot)
