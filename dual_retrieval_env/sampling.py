"""Sampling of random retrieval instances (:func:`sample_scene`, behind :meth:`Scene.sample`).

Objects are drawn uniformly inside the shelf without overlap; the target is drawn
first, where every robot's workspace reaches it and the hand fits beside the walls.
With fewer than ``SMALL_N`` objects the first obstacle stands straight in front of
the target, since uniform draws of so few objects are almost always trivial.
An instance is rejected and redrawn when it is trivial (some robot can pick the
target with no relocation) or infeasible (no robot can pick any object, or no robot
has a relocation plan) -- the paper's assumption (iii).
"""

from __future__ import annotations

import math
from collections.abc import Generator
from typing import TypeVar

import numpy as np

from dual_retrieval_env import tgraph
from dual_retrieval_env.arm import capability
from dual_retrieval_env.world.checks import check_int
from dual_retrieval_env.world.scene import Scene, SceneObject, Shelf, check_layout

_T = TypeVar("_T")

#: Densest packing of equal discs in the plane; beyond it no placement exists.
_HEX_DENSITY = math.pi / (2 * math.sqrt(3))
#: Draws per object before an instance attempt is given up.
_TRIES_PER_OBJECT = 400
#: Below this many objects a uniform draw is almost never non-trivial (one or two
#: obstacles rarely hide the target from every approach), so the first obstacle is
#: placed straight in front of the target; from SMALL_N on, placement is uniform.
SMALL_N = 6


def check_args(n_objects: int, radius_range, height_range, min_gap: float, max_attempts: int, shelf: Shelf) -> None:
    """Raise ``ValueError`` naming the first sampling argument that is impossible."""
    if not isinstance(shelf, Shelf):
        raise ValueError(f"shelf must be a Shelf, got {type(shelf).__name__}")
    check_int("n_objects", n_objects, 2)
    lo, hi = radius_range
    if not 0 < lo <= hi:
        raise ValueError(f"radius_range must satisfy 0 < low <= high, got {radius_range}")
    hlo, hhi = height_range
    if not 0 < hlo <= hhi <= shelf.height:
        raise ValueError(f"height_range must satisfy 0 < low <= high <= shelf height, got {height_range}")
    if min_gap < 0:
        raise ValueError(f"min_gap must be >= 0, got {min_gap}")
    if max_attempts < 1:
        raise ValueError(f"max_attempts must be >= 1, got {max_attempts}")
    if 2 * hi > min(shelf.width, shelf.depth):
        raise ValueError(f"radius_range high {hi} does not fit in the shelf")
    need = n_objects * math.pi * (lo + min_gap / 2) ** 2
    if need > _HEX_DENSITY * shelf.width * shelf.depth:
        raise ValueError(
            f"cannot place {n_objects} objects of radius >= {lo} m with gap {min_gap} m "
            f"in a {shelf.width} x {shelf.depth} m shelf"
        )


def _uniform(rng: np.random.Generator, low: float, high: float) -> float:
    """``rng.uniform(low, high)``: the same draw (numpy computes ``low + (high - low) * u``
    from the same double ``u``), without its per-call cost on a scalar."""
    return low + (high - low) * rng.random()


def _draw_position(rng: np.random.Generator, shelf: Shelf, r: float, lo_x: float | None = None) -> tuple[float, float]:
    hw = shelf.width / 2 if lo_x is None else lo_x
    return _uniform(rng, -hw + r, hw - r), _uniform(rng, r, shelf.depth - r)


def _workspaces(shelf, robots) -> list:
    """Every robot's capability map in this layout (the probe scene only names the layout)."""
    probe = Scene.drawn(shelf, robots, (SceneObject(0.0, shelf.depth / 2, 0.01, 0.1),), 0)
    return [capability.for_robot(probe, r) for r in range(len(robots))]


def _draw_target(rng, shelf, robots, r, geometry, grasp_z: float, maps) -> tuple[float, float] | None:
    """A target spot inside every robot's workspace (the paper's W = W_1 ^ ... ^ W_M).

    Workspace: the robot's capability map (``maps``) reaches the spot from some
    direction at ``grasp_z`` (the lowest grasp height the sampled heights allow).
    """
    # The hand must fit between the target and a side wall, or nobody could pick it.
    half = shelf.width / 2 - geometry.hand_half_width - geometry.margin
    for _ in range(_TRIES_PER_OBJECT):
        p = _draw_position(rng, shelf, r, half + r)
        if all(m.reachable(p[0] - base[0], p[1], grasp_z) for m, base in zip(maps, robots)):
            return p
    return None


def _draw_occluder(rng, target: tuple[float, float], r_t: float, r: float, min_gap: float) -> tuple[float, float]:
    """A spot straight in front of the target (towards the opening)."""
    gap = r_t + r + min_gap + _uniform(rng, 0.0, 0.03)
    return target[0] + _uniform(rng, -0.01, 0.01), target[1] + -gap


def _clear_of(pos: list[tuple[float, float]], radii: list[float], p: tuple[float, float], min_gap: float) -> bool:
    """The spot ``p`` for the next object (``radii[len(pos)]``) keeps ``min_gap`` from every one placed.

    Distances as ``np.linalg.norm`` takes them (the squares' sum, then its root), in
    Python floats: the same operations, so the same draws are accepted.
    """
    px, py, r = p[0], p[1], radii[len(pos)]
    for (x, y), rj in zip(pos, radii):
        dx, dy = x - px, y - py
        if not math.sqrt(dx * dx + dy * dy) >= rj + r + min_gap:
            return False
    return True


def _draw_layout(rng, n, shelf, robots, radius_range, min_gap, geometry, grasp_z, maps):
    radii = rng.uniform(*radius_range, size=n)
    target_pos = _draw_target(rng, shelf, robots, radii[0], geometry, grasp_z, maps)
    if target_pos is None:
        return None
    pos, sizes = [target_pos], radii.tolist()
    for k in range(1, n):
        for _ in range(_TRIES_PER_OBJECT):
            if k == 1 and n < SMALL_N:
                p = _draw_occluder(rng, target_pos, radii[0], radii[1], min_gap)
                if p[1] - radii[1] < 0:
                    return None
            else:
                p = _draw_position(rng, shelf, radii[k])
            if _clear_of(pos, sizes, p, min_gap):
                pos.append(p)
                break
        else:
            return None
    return np.asarray(pos, dtype=float), radii


def _acceptable(scene: Scene) -> Generator[None, None, bool]:
    """Paper assumption (iii): neither trivial nor infeasible. In stages: it yields
    between its checks (the first ``accessible`` builds the scene's T-graph tables)."""
    robots = range(scene.num_robots)
    if tgraph.entry_access(scene, scene.target).any():
        return False  # trivial, seen from the target's own entry fan (most rejected draws)
    access = []
    for r in robots:
        yield
        access.append(tgraph.accessible(scene, r))
    if any(scene.target in a for a in access):
        return False  # trivial
    if not any(access):
        return False  # infeasible: nothing can be grasped
    yield
    return any(tgraph.relocation_plan(scene, r) for r in robots)


def scene_stages(
    n_objects: int,
    rng: np.random.Generator,
    *,
    shelf: Shelf,
    robots: tuple[tuple[float, float], ...],
    radius_range: tuple[float, float],
    height_range: tuple[float, float],
    min_gap: float,
    max_attempts: int,
    geometry: tgraph.ArmGeometry = tgraph.DEFAULT_GEOMETRY,
) -> Generator[None, None, tuple[Scene, int]]:
    """:func:`sample_scene_with_attempts` in stages: a generator that yields between the
    sampler's stages (a layout draw, then each of its acceptance checks)
    and returns ``(scene, attempts)``.

    Run to its end (:func:`finish`) it draws exactly what ``sample_scene_with_attempts``
    draws; a batched vector env's worker pauses it between stages to answer a command.

    Raises:
        ValueError: as ``sample_scene_with_attempts``, when the arguments are checked
            (before the first stage) or once ``max_attempts`` draws have failed.
    """
    check_args(n_objects, radius_range, height_range, min_gap, max_attempts, shelf)
    check_layout(shelf, robots)  # the draws are built unchecked (Scene.drawn): what they do not make valid
    grasp_z = float(geometry.grasp_height(height_range[0]))
    maps = _workspaces(shelf, robots)
    for attempt in range(1, max_attempts + 1):
        yield
        layout = _draw_layout(rng, n_objects, shelf, robots, radius_range, min_gap, geometry, grasp_z, maps)
        if layout is None:
            continue
        pos, radii = layout
        heights = rng.uniform(*height_range, size=n_objects)
        # The target was drawn first; shuffle so its index carries no information.
        order = rng.permutation(n_objects)
        objects = tuple(
            SceneObject(float(pos[k, 0]), float(pos[k, 1]), float(radii[k]), float(heights[k])) for k in order
        )
        scene = Scene.drawn(shelf, robots, objects, int(np.flatnonzero(order == 0)[0]))
        yield
        if (yield from _acceptable(scene)):
            return scene, attempt
    raise ValueError(
        f"no valid instance with n_objects={n_objects} in {max_attempts} attempts "
        "(too dense, or every draw was trivial or infeasible)"
    )


def finish(stages: Generator[None, None, _T]) -> _T:
    """Run a generator of stages (:func:`scene_stages`) to its end; what it returns."""
    while True:
        try:
            next(stages)
        except StopIteration as done:
            return done.value


def sample_scene_with_attempts(n_objects: int, rng: np.random.Generator, **kw) -> tuple[Scene, int]:
    """Sample a valid instance; also return how many draws it took.

    Keywords: ``shelf``, ``robots``, ``radius_range``, ``height_range``, ``min_gap``,
    ``max_attempts`` and optionally ``geometry``, as :func:`scene_stages` takes them.

    Raises:
        ValueError: If the arguments are impossible or ``max_attempts`` draws all
            failed (too dense, or every draw trivial or infeasible).
    """
    return finish(scene_stages(n_objects, rng, **kw))


def sample_scene(cls: type[Scene], n_objects: int, rng: np.random.Generator, **kw) -> Scene:
    """:meth:`Scene.sample` without the attempt count."""
    scene, _ = sample_scene_with_attempts(n_objects, rng, **kw)
    return scene if cls is Scene else cls.from_dict(scene.to_dict())
