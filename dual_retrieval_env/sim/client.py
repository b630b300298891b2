"""The pybullet client of one environment (with :mod:`~.bullet` and :mod:`~.bodies`, the sim layer).

Why a wrapper: every environment owns its own physics client (``BulletClient``), so
several environments live side by side in one process without sharing state, and the
rest of the package (``robots.py``, ``motion/``) stays free of pybullet globals.
:class:`Sim` builds the world once -- shelf, side tables, cylinders, arms
(:mod:`dual_retrieval_env.sim.bodies`) -- and :meth:`Sim.set_scene` only re-poses
bodies and adds or removes cylinders, so a reset costs a few milliseconds instead
of reloading URDFs. The pybullet import itself and the client-free helpers
(transforms) are in :mod:`dual_retrieval_env.sim.bullet`.

Mounting (a documented choice): the shelf floor is the world plane z = 0, so scene
coordinates are world coordinates. The arms stand on pedestals whose top is at
``ROBOT_BASE_Z`` (below the shelf floor; the stands, and the cabinet under the shelf,
reach down to the room floor at ``GROUND_Z`` and are visual only), which puts the shoulder at a height from
which horizontal side grasps 0.05-0.2 m above the shelf floor are comfortable over the
whole shelf depth. Each robot has a side table (top at ``TABLE_Z`` = 0.08 m) holding its place
slots, outside the shelf on the robot's own side.

In ``planned`` and ``geometric`` mode nothing is simulated dynamically (``stepSimulation``
is never called): bodies are kinematically posed and queried for contacts.
``motion="physics"`` steps the same world through the calls of
:mod:`dual_retrieval_env.sim.dynamics`. Cylinders get a small mass only so
that Bullet computes their contacts with other static geometry (a carried cylinder
against the shelf); with mass 0 Bullet skips static-static pairs.
"""

from __future__ import annotations

import functools
import weakref
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from dual_retrieval_env.sim import bullet
from dual_retrieval_env.sim.bodies import WorldBuilder, camera_pose
from dual_retrieval_env.sim.bullet import bullet_client, display_available, pybullet, pybullet_data, quiet_native_output
from dual_retrieval_env.sim.dynamics import DynamicsCalls
from dual_retrieval_env.sim.focus import FocusCalls
from dual_retrieval_env.sim.geometry import GeometryCalls
from dual_retrieval_env.world.scene import Shelf

_gui_owner: weakref.ref[Sim] | None = None


class Sim(WorldBuilder, DynamicsCalls, GeometryCalls, FocusCalls):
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
            RuntimeError: If ``gui`` and another live Sim already owns the GUI, or if
                there is no display (``DISPLAY`` unset or not answering): pybullet's
                GUI connect would otherwise exit the process without a message.
        """
        global _gui_owner
        self._client: bullet_client.BulletClient | None = None
        self.gui = bool(gui)
        if self.gui:
            if _gui_owner is not None and _gui_owner() is not None and _gui_owner().is_open:
                raise RuntimeError("pybullet allows one GUI per process: close the other GUI Sim first")
            if not display_available():
                raise RuntimeError(
                    "the pybullet GUI needs a display, and there is none (DISPLAY is unset or does not answer); "
                    "use render_mode='rgb_array', or set DISPLAY (e.g. run under xvfb-run)"
                )
        mode = pybullet.GUI if self.gui else pybullet.DIRECT
        with quiet_native_output():
            self._client = bullet_client.BulletClient(connection_mode=mode)
        if self.gui:
            _gui_owner = weakref.ref(self)
        self._client.setAdditionalSearchPath(pybullet_data.getDataPath())
        self._hot_fns: dict[str, Any] = {}
        self.bodies: dict[str, int] = {}
        self.counters: dict[str, int] = {"ik": 0, "collision": 0}
        self._world_version = 0  # bumped whenever a body is created or removed (bodies)
        self._focus_key: tuple | None = None  # (moving bodies, world version, body count) in force
        self._filters: dict[tuple[int, int], tuple[int, int]] = {}  # (body, link) -> (group, mask) set by focus
        self._pairs_off: set[tuple[int, int, int]] = set()  # (body, link a, link b) switched off by focus
        self._robots: list[int] = []  # bodies loaded by load_robot (arms with self-collision)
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

    def load_robot(self, name: str, urdf: str, pos: Sequence[float], quat: Sequence[float]) -> int:
        """Load a fixed-base URDF with self-collision enabled, registered as ``name``."""
        if name in self.bodies:
            self.set_pose(self.bodies[name], pos, quat)
            return self.bodies[name]
        flags = pybullet.URDF_USE_SELF_COLLISION
        self.bodies[name] = self._p.loadURDF(urdf, list(pos), list(quat), useFixedBase=True, flags=flags)
        self._robots.append(self.bodies[name])
        self._world_changed()
        return self.bodies[name]

    # -- kinematic state -----------------------------------------------------------
    def get_pose(self, body: int) -> tuple[np.ndarray, np.ndarray]:
        """A body's base position and quaternion (x, y, z, w)."""
        pos, quat = self._hot("getBasePositionAndOrientation")(body)
        return np.array(pos), np.array(quat)

    def joint_info(self, body: int) -> list[dict[str, Any]]:
        """Per joint: index, name, type ('revolute'|'prismatic'|'fixed'), limits, vmax."""
        kinds = {pybullet.JOINT_REVOLUTE: "revolute", pybullet.JOINT_PRISMATIC: "prismatic"}
        out = []
        for j in range(self._p.getNumJoints(body)):
            info = self._p.getJointInfo(body, j)
            out.append(
                {
                    "index": j,
                    "name": info[1].decode(),
                    "link": info[12].decode(),
                    "type": kinds.get(info[2], "fixed"),
                    "lower": info[8],
                    "upper": info[9],
                    "vmax": info[11],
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
        return np.array([s[0] for s in self._hot("getJointStates")(body, list(joints))])

    def link_pose(self, body: int, link: int) -> tuple[np.ndarray, np.ndarray]:
        """World position and quaternion of a link frame (forward kinematics)."""
        s = self._hot("getLinkState")(body, link, computeForwardKinematics=True)
        return np.array(s[4]), np.array(s[5])

    def inverse_kinematics(
        self,
        body: int,
        link: int,
        pos: Sequence[float],
        quat: Sequence[float],
        lower: Sequence[float],
        upper: Sequence[float],
        ranges: Sequence[float],
        rest: Sequence[float] | None,
        max_iters: int = 100,
        threshold: float = 1e-5,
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
                body,
                link,
                list(pos),
                list(quat),
                lowerLimits=list(lower),
                upperLimits=list(upper),
                jointRanges=list(ranges),
                restPoses=list(rest),
                maxNumIterations=max_iters,
                residualThreshold=threshold,
            )
        return np.array(q)

    # Client-free transforms (dual_retrieval_env.sim.bullet), kept as Sim's static methods.
    multiply_transforms = staticmethod(bullet.multiply_transforms)
    invert_transform = staticmethod(bullet.invert_transform)
    quat_from_matrix = staticmethod(bullet.quat_from_matrix)
    matrix_from_quat = staticmethod(bullet.matrix_from_quat)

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
        pts = self._hot("getClosestPoints")(a, b, distance, **kw)
        return [(c[3], c[4], c[8]) for c in pts]

    # -- rendering -----------------------------------------------------------------
    def render_rgb(self, width: int = 640, height: int = 480, camera: str = "front") -> np.ndarray:
        """An RGB image from one of the fixed cameras (:data:`CAMERAS`).

        Args:
            width, height: Image size in pixels.
            camera: ``"front"`` (in front of and above the opening), ``"top"`` (under
                the shelf's ceiling, looking down into the clutter) or ``"side"``
                (from the right of the opening, looking in obliquely).

        Returns:
            (height, width, 3) uint8 array (TinyRenderer, works headless).

        Raises:
            ValueError: If ``camera`` is not one of :data:`CAMERAS`.
        """
        eye, target, up, fov = camera_pose(self._shelf or Shelf(), camera)
        p = self._p
        view = p.computeViewMatrix(cameraEyePosition=eye, cameraTargetPosition=target, cameraUpVector=up)
        proj = p.computeProjectionMatrixFOV(fov=fov, aspect=width / height, nearVal=0.01, farVal=5.0)
        img = p.getCameraImage(width, height, view, proj, renderer=pybullet.ER_TINY_RENDERER)
        rgba = np.asarray(img[2], dtype=np.uint8).reshape(height, width, 4)
        return rgba[:, :, :3].copy()
