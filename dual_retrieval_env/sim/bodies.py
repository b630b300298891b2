"""Building the static world of a :class:`~dual_retrieval_env.sim.client.Sim`: shelf, side tables, cylinders.

Sim layer. :class:`WorldBuilder` is the part of :class:`Sim` that creates and
removes bodies; :meth:`WorldBuilder.set_scene` only re-poses bodies and adds or
removes cylinders, so a reset costs a few milliseconds instead of reloading URDFs.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

from dual_retrieval_env.arm.capability import BASE_Z
from dual_retrieval_env.world.places import SLOT_TOP_Z, slot_positions
from dual_retrieval_env.world.scene import Scene, SceneObject, Shelf

#: Shelf wall / floor / ceiling thickness (m).
WALL_THICKNESS = 0.02
#: Height of the arms' pedestal top (robot base) in world z (shelf floor is z = 0).
ROBOT_BASE_Z = BASE_Z
#: Height of the side tables' top (place slots) in world z.
TABLE_Z = SLOT_TOP_Z
#: Half width of a place-slot pedestal (m).
PEDESTAL_HALF = 0.045
#: The room floor (m): the arms' stands and the shelf's cabinet reach down to it (render only).
GROUND_Z = -0.85
#: Half width of a robot's stand (m).
STAND_HALF = 0.12
#: Colours (RGBA).
TARGET_RGBA = (0.85, 0.1, 0.1, 1.0)
OBJECT_RGBA = (0.25, 0.45, 0.85, 1.0)
SHELF_RGBA = (0.75, 0.6, 0.45, 1.0)
TABLE_RGBA = (0.55, 0.55, 0.55, 1.0)
STAND_RGBA = (0.35, 0.35, 0.38, 1.0)


def _dims(obj: SceneObject) -> tuple[float, float]:
    return obj.radius, obj.height


class WorldBuilder:
    """Body creation for :class:`~dual_retrieval_env.sim.client.Sim` (a mixin: it uses the Sim's client).

    Attributes:
        bodies: Body ids by name (see :class:`~dual_retrieval_env.sim.client.Sim`).
    """

    bodies: dict[str, int]
    _object_dims: dict[int, tuple[float, float]]
    _shelf: Shelf | None
    _tables_for: tuple | None
    _target: int | None
    _p: Any
    _world_changed: Any  # FocusCalls._world_changed: the collision focus follows body creation and removal
    _hot: Any  # Sim._hot: a pybullet function bound to the client (posing is on the planner's hot path)

    def set_pose(self, body: int, pos: Sequence[float], quat: Sequence[float] = (0, 0, 0, 1)) -> None:
        """Place a body's base."""
        self._hot("resetBasePositionAndOrientation")(body, list(pos), list(quat))

    def set_scene(self, scene: Scene, keep: Iterable[int] | None = None) -> None:
        """Make the world show ``scene``: shelf, tables, present cylinders.

        Present objects are created if missing (or if their size changed) and put
        upright on their scene pose. The shelf is rebuilt only if its dimensions
        changed. Arm bodies are not touched here -- see ``robots.make_robots``.

        Args:
            scene: The scene to show.
            keep: None for a new episode: the tables are rebuilt, the bodies of
                removed objects are deleted (whatever a previous episode left in the
                place slots too) and every cylinder is recoloured. Otherwise (a sync
                within an episode) the removed objects listed here stay where they
                are (those standing in place slots, which the motion layer tracks),
                the tables are rebuilt only if the bases moved, and only new
                cylinders are coloured.
        """
        fresh = keep is None
        kept = set() if fresh else set(keep)
        self._ensure_static(scene, force_tables=fresh)
        for i in list(self._object_dims):
            gone = i >= scene.n_objects or (i not in scene.present and i not in kept)
            if gone or (i in scene.present and self._object_dims[i] != _dims(scene.objects[i])):
                self.remove_object(i)
        for i in sorted(scene.present):
            obj = scene.objects[i]
            new = i not in self._object_dims
            if new:
                self._add_cylinder(i, obj)
            if new or fresh:
                rgba = TARGET_RGBA if i == scene.target else OBJECT_RGBA
                self._p.changeVisualShape(self.bodies[f"object_{i}"], -1, rgbaColor=rgba)
            self.set_pose(self.bodies[f"object_{i}"], (obj.x, obj.y, obj.height / 2))
        if fresh:
            self._target = scene.target

    def _ensure_static(self, scene: Scene, force_tables: bool = False) -> None:
        """Build the shelf and slot pedestals if missing or out of date."""
        if self._shelf != scene.shelf or "shelf" not in self.bodies:
            self._build_shelf(scene.shelf)
        if force_tables or self._tables_for != scene.robots:
            self._build_tables(scene)

    def _box_body(
        self, boxes: Sequence[tuple[Sequence[float], Sequence[float]]], rgba: Sequence[float], collide: bool = True
    ) -> int:
        """A static body made of boxes given as (centre, half extents); ``collide=False``: seen only."""
        p = self._p
        half = [list(h) for _, h in boxes]
        pos = [list(c) for c, _ in boxes]
        col = (
            p.createCollisionShapeArray([p.GEOM_BOX] * len(boxes), halfExtents=half, collisionFramePositions=pos)
            if collide
            else -1
        )
        vis = p.createVisualShapeArray(
            [p.GEOM_BOX] * len(boxes), halfExtents=half, visualFramePositions=pos, rgbaColors=[list(rgba)] * len(boxes)
        )
        body = p.createMultiBody(baseMass=0, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis)
        self._world_changed()
        return body

    def _build_shelf(self, shelf: Shelf) -> None:
        if "shelf" in self.bodies:
            self._remove_body(self.bodies.pop("shelf"))
        w, d, h, t = shelf.width / 2, shelf.depth, shelf.height, WALL_THICKNESS
        boxes = [
            ((0, d / 2, -t / 2), (w + t, d / 2, t / 2)),  # floor
            ((0, d + t / 2, h / 2), (w + t, t / 2, h / 2 + t)),  # back wall
            ((-w - t / 2, d / 2, h / 2), (t / 2, d / 2, h / 2 + t)),  # left wall
            ((w + t / 2, d / 2, h / 2), (t / 2, d / 2, h / 2 + t)),  # right wall
            ((0, d / 2, h + t / 2), (w + t, d / 2, t / 2)),  # ceiling
        ]
        self.bodies["shelf"] = self._box_body(boxes, SHELF_RGBA)
        # The cabinet the shelf stands on, down to the room floor: seen, never in the way.
        if "cabinet" in self.bodies:
            self._remove_body(self.bodies.pop("cabinet"))
        cabinet = ((0, d / 2, (GROUND_Z - t) / 2), (w + t, d / 2, (-t - GROUND_Z) / 2))
        self.bodies["cabinet"] = self._box_body([cabinet], SHELF_RGBA, collide=False)
        self._shelf = shelf

    def _build_tables(self, scene: Scene) -> None:
        """Per robot one body of slim slot pedestals (top at ``TABLE_Z``).

        Pedestals instead of a whole table: the Panda's wrist hangs ~0.15 m below a
        horizontal hand, and slim columns leave it room behind each slot.
        """

        for name in [n for n in self.bodies if n.startswith(("table_", "stand_"))]:
            self._remove_body(self.bodies.pop(name))
        self._tables_for = scene.robots
        half_h = (TABLE_Z - ROBOT_BASE_Z) / 2
        for r in range(scene.num_robots):
            boxes = [
                ((x, y, TABLE_Z - half_h), (PEDESTAL_HALF, PEDESTAL_HALF, half_h)) for x, y in slot_positions(scene, r)
            ]
            self.bodies[f"table_{r}"] = self._box_body(boxes, TABLE_RGBA)
            bx, by = scene.robots[r]
            stand = ((bx, by, (GROUND_Z + ROBOT_BASE_Z) / 2), (STAND_HALF, STAND_HALF, (ROBOT_BASE_Z - GROUND_Z) / 2))
            self.bodies[f"stand_{r}"] = self._box_body([stand], STAND_RGBA, collide=False)

    def _add_cylinder(self, i: int, o: SceneObject) -> None:
        p = self._p
        col = p.createCollisionShape(p.GEOM_CYLINDER, radius=o.radius, height=o.height)
        vis = p.createVisualShape(p.GEOM_CYLINDER, radius=o.radius, length=o.height, rgbaColor=OBJECT_RGBA)
        self.bodies[f"object_{i}"] = p.createMultiBody(
            baseMass=0.1, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis
        )
        self._object_dims[i] = (o.radius, o.height)
        self._world_changed()

    def _remove_body(self, body: int) -> None:
        self._p.removeBody(body)
        self._world_changed(removed=body)

    def remove_object(self, i: int) -> None:
        """Delete object ``i``'s body if it exists."""
        if i in self._object_dims:
            self._remove_body(self.bodies.pop(f"object_{i}"))
            del self._object_dims[i]

    def object_body(self, i: int) -> int | None:
        """Body id of object ``i`` or None if it is not in the world."""
        return self.bodies.get(f"object_{i}")


#: The fixed cameras of ``Sim.render_rgb`` (the env's ``camera`` argument).
CAMERAS = ("front", "top", "side")


def camera_pose(shelf: Shelf, camera: str) -> tuple[list[float], list[float], list[float], float]:
    """(eye, target, up vector, vertical fov in deg) of a named camera for ``shelf``.

    The top camera sits just under the ceiling (the ceiling is opaque, and the top
    of the shelf is closed), image up pointing into the shelf.

    Raises:
        ValueError: If ``camera`` is not one of :data:`CAMERAS`.
    """
    if camera not in CAMERAS:
        raise ValueError(f"camera must be one of {list(CAMERAS)}, got {camera!r}")
    d, h = shelf.depth, shelf.height
    if camera == "front":
        return [0.0, -1.35, 1.15], [0.0, d * 0.45, 0.05], [0, 0, 1], 60.0
    if camera == "top":
        return [0.0, d * 0.5, h - 0.02], [0.0, d * 0.5, 0.0], [0, 1, 0], 60.0
    return [shelf.width / 2 + 0.75, -0.75, 0.65], [0.0, d * 0.4, 0.1], [0, 0, 1], 50.0
