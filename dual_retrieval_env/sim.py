"""The only module of the package that talks to pybullet.

Why a wrapper: every environment owns its own physics client (``BulletClient``), so
several environments live side by side in one process without sharing state, and the
rest of the package (``robots.py``, ``motion.py``) stays free of pybullet globals.
:class:`Sim` builds the world once -- shelf, side tables, cylinders, arms -- and
:meth:`Sim.set_scene` only re-poses bodies and adds or removes cylinders, so a reset
costs a few milliseconds instead of reloading URDFs.

Mounting (a documented choice): the shelf floor is the world plane z = 0, so scene
coordinates are world coordinates. The arms stand on pedestals whose top is at
``ROBOT_BASE_Z`` (below the shelf floor; the stands, and the cabinet under the shelf,
reach down to the room floor at ``GROUND_Z`` and are visual only), which puts the shoulder at a height from
which horizontal side grasps 0.05-0.2 m above the shelf floor are comfortable over the
whole shelf depth. Each robot has a side table (top at ``TABLE_Z`` = 0.08 m) holding its place
slots, outside the shelf on the robot's own side.

Nothing is ever simulated dynamically (``stepSimulation`` is never called): bodies
are kinematically posed and queried for contacts. Cylinders get a small mass only so
that Bullet computes their contacts with other static geometry (a carried cylinder
against the shelf); with mass 0 Bullet skips static-static pairs.
"""

from __future__ import annotations

import contextlib
import functools
import os
import sys
import weakref
from typing import Any, Iterable, Iterator, Sequence

import numpy as np


@contextlib.contextmanager
def _quiet_native_output() -> Iterator[None]:
    """Silence C-level stdout/stderr (pybullet prints its build time and argv[0])."""
    try:
        sys.stdout.flush(), sys.stderr.flush()
        saved = [os.dup(1), os.dup(2)]
    except (OSError, ValueError):  # no real file descriptors (e.g. captured streams)
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1), os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved[0], 1), os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)


with _quiet_native_output():
    import pybullet
    import pybullet_data
    from pybullet_utils import bullet_client

from dual_retrieval_env.capability import BASE_Z
from dual_retrieval_env.places import SLOT_TOP_Z, slot_positions
from dual_retrieval_env.scene import Scene, SceneObject, Shelf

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

_gui_owner: "weakref.ref[Sim] | None" = None


def connection_is_open(client_id: int) -> bool:
    """Whether the pybullet physics server ``client_id`` is still connected."""
    return bool(pybullet.getConnectionInfo(physicsClientId=client_id)["isConnected"])


def open_connections(max_id: int = 64) -> list[int]:
    """Ids of all pybullet connections currently open in this process (for tests)."""
    return [i for i in range(max_id) if connection_is_open(i)]


class Sim:
    """One pybullet world: named bodies, kinematic posing and collision queries.

    Attributes:
        bodies: Body ids by name: ``"shelf"``, ``"table_<r>"``, ``"panda_<r>"``,
            ``"object_<i>"`` (only objects that currently exist in the world).
        counters: Query counts, keys ``"ik"`` and ``"collision"`` (one per
            configuration checked) -- benchmarks read these.
        gui: Whether this Sim owns the (single) GUI connection.
    """

    def __init__(self, shelf: Shelf | None = None, gui: bool = False) -> None:
        """Connect a fresh physics client (DIRECT, or GUI if ``gui``).

        Args:
            shelf: Build this shelf right away (else on the first ``set_scene``).
            gui: Open the pybullet GUI (one per process).

        Raises:
            RuntimeError: If ``gui`` and another live Sim already owns the GUI.
        """
        global _gui_owner
        self._client: bullet_client.BulletClient | None = None
        self.gui = bool(gui)
        if self.gui:
            if _gui_owner is not None and _gui_owner() is not None and _gui_owner().is_open:
                raise RuntimeError("pybullet allows one GUI per process: close the other GUI Sim first")
        mode = pybullet.GUI if self.gui else pybullet.DIRECT
        with _quiet_native_output():
            self._client = bullet_client.BulletClient(connection_mode=mode)
        if self.gui:
            _gui_owner = weakref.ref(self)
        self._client.setAdditionalSearchPath(pybullet_data.getDataPath())
        self._hot_fns: dict[str, Any] = {}
        self.bodies: dict[str, int] = {}
        self.counters: dict[str, int] = {"ik": 0, "collision": 0}
        self._shelf: Shelf | None = None
        self._object_dims: dict[int, tuple[float, float]] = {}
        self._target: int | None = None
        self._tables_for: tuple | None = None
        if shelf is not None:
            self._build_shelf(shelf)

    # -- lifecycle -----------------------------------------------------------------
    @property
    def is_open(self) -> bool:
        """Whether the client is still connected."""
        return self._client is not None

    @property
    def client_id(self) -> int:
        """The pybullet physics client id (for diagnostics)."""
        return self._p._client

    @property
    def _p(self) -> bullet_client.BulletClient:
        if self._client is None:
            raise RuntimeError("this Sim has been closed")
        return self._client

    def _hot(self, name: str):
        """A pybullet function bound to this client, skipping BulletClient's per-call
        ``__getattr__`` (it inspects the function on every call: ~7 % of planning)."""
        if self._client is None:  # a cached binding must never outlive the client
            raise RuntimeError("this Sim has been closed")
        fn = self._hot_fns.get(name)
        if fn is None:
            fn = self._hot_fns[name] = functools.partial(getattr(pybullet, name), physicsClientId=self._client._client)
        return fn

    def close(self) -> None:
        """Disconnect the client; safe to call more than once."""
        client, self._client = self._client, None
        if client is not None:
            try:
                client.disconnect()
            except Exception:  # pragma: no cover - interpreter shutdown
                pass
            # BulletClient.__del__ would try to disconnect again otherwise.
            client._client = -1
        self.bodies = {}
        self._hot_fns = {}

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # pragma: no cover - interpreter shutdown
            pass

    def __enter__(self) -> Sim:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # -- world building ------------------------------------------------------------
    def set_scene(self, scene: Scene) -> None:
        """Make the world show ``scene``: shelf, tables, present cylinders.

        Shelf and tables are rebuilt only if the dimensions or bases changed. Present
        objects are (re)posed upright on the shelf floor; bodies of removed objects
        are deleted (whatever a previous episode left in the place slots too). Arm
        bodies are not touched here -- see ``robots.make_robots``.
        """
        self._ensure_static(scene, force_tables=True)
        for i in list(self._object_dims):
            keep = i < scene.n_objects and i in scene.present
            if not keep or self._object_dims[i] != (scene.objects[i].radius, scene.objects[i].height):
                self.remove_object(i)
        for i in sorted(scene.present):
            o = scene.objects[i]
            if i not in self._object_dims:
                self._add_cylinder(i, o)
            self.set_pose(self.bodies[f"object_{i}"], (o.x, o.y, o.height / 2))
        self._target = scene.target
        for i in self._object_dims:
            rgba = TARGET_RGBA if i == scene.target else OBJECT_RGBA
            self._p.changeVisualShape(self.bodies[f"object_{i}"], -1, rgbaColor=rgba)

    def sync_objects(self, scene: Scene, keep: Iterable[int] = ()) -> None:
        """Pose the present objects of ``scene`` without touching relocated ones.

        Present objects are created if missing and put back on their scene pose;
        bodies of removed objects are deleted unless listed in ``keep`` (objects
        standing in place slots, which the motion layer tracks).
        """
        self._ensure_static(scene)
        keep = set(keep)
        for i in list(self._object_dims):
            if i >= scene.n_objects or (i not in scene.present and i not in keep):
                self.remove_object(i)
            elif i in scene.present and self._object_dims[i] != (scene.objects[i].radius, scene.objects[i].height):
                self.remove_object(i)
        for i in sorted(scene.present):
            o = scene.objects[i]
            if i not in self._object_dims:
                self._add_cylinder(i, o)
                rgba = TARGET_RGBA if i == scene.target else OBJECT_RGBA
                self._p.changeVisualShape(self.bodies[f"object_{i}"], -1, rgbaColor=rgba)
            self.set_pose(self.bodies[f"object_{i}"], (o.x, o.y, o.height / 2))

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
        col = (p.createCollisionShapeArray([p.GEOM_BOX] * len(boxes), halfExtents=half, collisionFramePositions=pos)
               if collide else -1)
        vis = p.createVisualShapeArray(
            [p.GEOM_BOX] * len(boxes), halfExtents=half, visualFramePositions=pos, rgbaColors=[list(rgba)] * len(boxes)
        )
        return p.createMultiBody(baseMass=0, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis)

    def _build_shelf(self, shelf: Shelf) -> None:
        if "shelf" in self.bodies:
            self._p.removeBody(self.bodies.pop("shelf"))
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
            self._p.removeBody(self.bodies.pop("cabinet"))
        cabinet = ((0, d / 2, (GROUND_Z - t) / 2), (w + t, d / 2, (-t - GROUND_Z) / 2))
        self.bodies["cabinet"] = self._box_body([cabinet], SHELF_RGBA, collide=False)
        self._shelf = shelf

    def _build_tables(self, scene: Scene) -> None:
        """Per robot one body of slim slot pedestals (top at ``TABLE_Z``).

        Pedestals instead of a whole table: the Panda's wrist hangs ~0.15 m below a
        horizontal hand, and slim columns leave it room behind each slot.
        """

        for name in [n for n in self.bodies if n.startswith(("table_", "stand_"))]:
            self._p.removeBody(self.bodies.pop(name))
        self._tables_for = scene.robots
        half_h = (TABLE_Z - ROBOT_BASE_Z) / 2
        for r in range(scene.num_robots):
            boxes = [((x, y, TABLE_Z - half_h), (PEDESTAL_HALF, PEDESTAL_HALF, half_h)) for x, y in slot_positions(scene, r)]
            self.bodies[f"table_{r}"] = self._box_body(boxes, TABLE_RGBA)
            bx, by = scene.robots[r]
            stand = ((bx, by, (GROUND_Z + ROBOT_BASE_Z) / 2), (STAND_HALF, STAND_HALF, (ROBOT_BASE_Z - GROUND_Z) / 2))
            self.bodies[f"stand_{r}"] = self._box_body([stand], STAND_RGBA, collide=False)

    def _add_cylinder(self, i: int, o: SceneObject) -> None:
        p = self._p
        col = p.createCollisionShape(p.GEOM_CYLINDER, radius=o.radius, height=o.height)
        vis = p.createVisualShape(p.GEOM_CYLINDER, radius=o.radius, length=o.height, rgbaColor=OBJECT_RGBA)
        self.bodies[f"object_{i}"] = p.createMultiBody(baseMass=0.1, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis)
        self._object_dims[i] = (o.radius, o.height)

    def remove_object(self, i: int) -> None:
        """Delete object ``i``'s body if it exists."""
        if i in self._object_dims:
            self._p.removeBody(self.bodies.pop(f"object_{i}"))
            del self._object_dims[i]

    def object_body(self, i: int) -> int | None:
        """Body id of object ``i`` or None if it is not in the world."""
        return self.bodies.get(f"object_{i}")

    def load_robot(self, name: str, urdf: str, pos: Sequence[float], quat: Sequence[float]) -> int:
        """Load a fixed-base URDF with self-collision enabled, registered as ``name``."""
        if name in self.bodies:
            self.set_pose(self.bodies[name], pos, quat)
            return self.bodies[name]
        flags = pybullet.URDF_USE_SELF_COLLISION
        self.bodies[name] = self._p.loadURDF(urdf, list(pos), list(quat), useFixedBase=True, flags=flags)
        return self.bodies[name]

    # -- kinematic state -----------------------------------------------------------
    def set_pose(self, body: int, pos: Sequence[float], quat: Sequence[float] = (0, 0, 0, 1)) -> None:
        """Place a body's base."""
        self._p.resetBasePositionAndOrientation(body, list(pos), list(quat))

    def get_pose(self, body: int) -> tuple[np.ndarray, np.ndarray]:
        """A body's base position and quaternion (x, y, z, w)."""
        pos, quat = self._p.getBasePositionAndOrientation(body)
        return np.array(pos), np.array(quat)

    def joint_info(self, body: int) -> list[dict[str, Any]]:
        """Per joint: index, name, type ('revolute'|'prismatic'|'fixed'), limits, vmax."""
        kinds = {pybullet.JOINT_REVOLUTE: "revolute", pybullet.JOINT_PRISMATIC: "prismatic"}
        out = []
        for j in range(self._p.getNumJoints(body)):
            info = self._p.getJointInfo(body, j)
            out.append(
                {
                    "index": j, "name": info[1].decode(), "link": info[12].decode(),
                    "type": kinds.get(info[2], "fixed"), "lower": info[8], "upper": info[9], "vmax": info[11],
                }
            )
        return out

    def set_joints(self, body: int, joints: Sequence[int], values: Iterable[float]) -> None:
        """Reset joint positions (zero velocity), no dynamics, in one pybullet call.

        The motion layer resets the arm once per configuration it checks, so one
        batched call instead of one per joint is a hot-path saving.
        """
        targets = [[float(v)] for v in values]
        self._hot("resetJointStatesMultiDof")(body, list(joints), targets, [[0.0]] * len(targets))

    def get_joints(self, body: int, joints: Sequence[int]) -> np.ndarray:
        """Current joint positions."""
        return np.array([s[0] for s in self._p.getJointStates(body, list(joints))])

    def link_pose(self, body: int, link: int) -> tuple[np.ndarray, np.ndarray]:
        """World position and quaternion of a link frame (forward kinematics)."""
        s = self._p.getLinkState(body, link, computeForwardKinematics=True)
        return np.array(s[4]), np.array(s[5])

    def inverse_kinematics(
        self, body: int, link: int, pos: Sequence[float], quat: Sequence[float],
        lower: Sequence[float], upper: Sequence[float], ranges: Sequence[float], rest: Sequence[float] | None,
        max_iters: int = 100, threshold: float = 1e-5,
    ) -> np.ndarray:
        """One ``calculateInverseKinematics`` call with null-space arrays (all movable DoF).

        With ``rest=None`` the null-space arrays are omitted (plain IK).

        Counts as one IK query in ``counters["ik"]``.
        """
        self.counters["ik"] += 1
        if rest is None:  # plain damped least squares: accurate, no null-space pull
            q = self._p.calculateInverseKinematics(
                body, link, list(pos), list(quat), maxNumIterations=max_iters, residualThreshold=threshold
            )
        else:
            q = self._p.calculateInverseKinematics(
                body, link, list(pos), list(quat), lowerLimits=list(lower), upperLimits=list(upper),
                jointRanges=list(ranges), restPoses=list(rest), maxNumIterations=max_iters, residualThreshold=threshold,
            )
        return np.array(q)

    @staticmethod
    def multiply_transforms(p1, q1, p2, q2) -> tuple[np.ndarray, np.ndarray]:
        """Compose two rigid transforms (position, quaternion)."""
        pos, quat = pybullet.multiplyTransforms(list(p1), list(q1), list(p2), list(q2))
        return np.array(pos), np.array(quat)

    @staticmethod
    def invert_transform(p1, q1) -> tuple[np.ndarray, np.ndarray]:
        """Invert a rigid transform (position, quaternion)."""
        pos, quat = pybullet.invertTransform(list(p1), list(q1))
        return np.array(pos), np.array(quat)

    @staticmethod
    def quat_from_matrix(m: np.ndarray) -> np.ndarray:
        """Quaternion (x, y, z, w) of a 3x3 rotation matrix."""
        m = np.asarray(m, dtype=float)
        w = np.sqrt(max(0.0, 1 + m[0, 0] + m[1, 1] + m[2, 2])) / 2
        x = np.copysign(np.sqrt(max(0.0, 1 + m[0, 0] - m[1, 1] - m[2, 2])) / 2, m[2, 1] - m[1, 2])
        y = np.copysign(np.sqrt(max(0.0, 1 - m[0, 0] + m[1, 1] - m[2, 2])) / 2, m[0, 2] - m[2, 0])
        z = np.copysign(np.sqrt(max(0.0, 1 - m[0, 0] - m[1, 1] + m[2, 2])) / 2, m[1, 0] - m[0, 1])
        q = np.array([x, y, z, w])
        return q / np.linalg.norm(q)

    @staticmethod
    def matrix_from_quat(q: Sequence[float]) -> np.ndarray:
        """3x3 rotation matrix of a quaternion (x, y, z, w)."""
        return np.array(pybullet.getMatrixFromQuaternion(list(q))).reshape(3, 3)

    # -- collision queries ---------------------------------------------------------
    def contacts(self, body: int, margin: float = 0.0) -> list[tuple[int, int, int, float]]:
        """Contacts of ``body`` with anything, as (linkA, bodyB, linkB, distance).

        Runs the broadphase once (``performCollisionDetection``) and keeps contact
        points closer than ``margin`` (negative distance = penetration). Counts as
        one collision query.
        """
        self.counters["collision"] += 1
        p = self._p
        p.performCollisionDetection()
        return [(c[3], c[2], c[4], c[8]) for c in p.getContactPoints(bodyA=body) if c[8] < margin]

    def contacts_fast(self, bodies: Sequence[int], margin: float = 0.0) -> list[tuple[int, int, int, int, float]]:
        """Contacts of several bodies after one broadphase: (bodyA, linkA, bodyB, linkB, d)."""
        self.counters["collision"] += 1
        self._hot("performCollisionDetection")()
        contacts = self._hot("getContactPoints")
        out = []
        for b in bodies:
            out.extend((b, c[3], c[2], c[4], c[8]) for c in contacts(bodyA=b) if c[8] < margin)
        return out

    def closest(self, a: int, b: int, distance: float, link_a: int | None = None) -> list[tuple[int, int, float]]:
        """Pairs (linkA, linkB, d) of bodies ``a`` and ``b`` closer than ``distance``."""
        kw = {} if link_a is None else {"linkIndexA": link_a}
        pts = self._p.getClosestPoints(a, b, distance, **kw)
        return [(c[3], c[4], c[8]) for c in pts]

    # -- rendering -----------------------------------------------------------------
    def render_rgb(self, width: int = 640, height: int = 480) -> np.ndarray:
        """An RGB image from a fixed camera in front of and above the shelf.

        Returns:
            (height, width, 3) uint8 array (TinyRenderer, works headless).
        """
        p = self._p
        shelf = self._shelf or Shelf()
        target = [0.0, shelf.depth * 0.45, 0.05]
        view = p.computeViewMatrix(cameraEyePosition=[0.0, -1.35, 1.15], cameraTargetPosition=target, cameraUpVector=[0, 0, 1])
        proj = p.computeProjectionMatrixFOV(fov=60, aspect=width / height, nearVal=0.05, farVal=5.0)
        img = p.getCameraImage(width, height, view, proj, renderer=pybullet.ER_TINY_RENDERER)
        rgba = np.asarray(img[2], dtype=np.uint8).reshape(height, width, 4)
        return rgba[:, :, :3].copy()
