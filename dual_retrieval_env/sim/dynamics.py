"""The pybullet calls of dynamic execution (``motion="physics"``), as methods of :class:`~.client.Sim`.

Sim layer. Thin wrappers, one pybullet call each, so that the physics executor
(:mod:`dual_retrieval_env.mmas.dynamic_execution`, :mod:`dual_retrieval_env.mmas.physics`) never touches
pybullet: time stepping, joint motors, dynamics parameters, contact queries after a
step, in-memory states (the planner poses bodies kinematically between executions,
and the simulated state is restored afterwards) and the optional weld constraint.
Nothing here is called in ``planned`` or ``geometric`` mode.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np


class DynamicsCalls:
    """Dynamic-simulation calls of :class:`~dual_retrieval_env.sim.client.Sim` (a mixin over its client)."""

    _p: Any

    def _hot(self, name: str): ...  # provided by Sim

    def setup_dynamics(self, time_step: float, solver_iterations: int, gravity: float = -9.81) -> None:
        """Gravity, a fixed time step and a fixed solver iteration count (deterministic stepping)."""
        self._p.setGravity(0, 0, gravity)
        self._p.setPhysicsEngineParameter(
            fixedTimeStep=time_step, numSolverIterations=solver_iterations, deterministicOverlappingPairs=1
        )

    def step(self) -> None:
        """One ``stepSimulation`` of the fixed time step."""
        self._hot("stepSimulation")()

    def set_dynamics(self, body: int, link: int = -1, **params: float) -> None:
        """``changeDynamics`` (mass, lateralFriction, spinningFriction, rollingFriction, ...)."""
        self._p.changeDynamics(body, link, **params)

    def allow_sleep(self, body: int) -> None:
        """Let Bullet put ``body`` to sleep while it rests (a contact wakes it)."""
        self._p.changeDynamics(body, -1, activationState=self._p.ACTIVATION_STATE_ENABLE_SLEEPING)

    def drive_joints(
        self,
        body: int,
        joints: Sequence[int],
        positions: Sequence[float],
        velocities: Sequence[float],
        forces: Sequence[float],
        kp: float,
        kd: float,
    ) -> None:
        """Position control of ``joints`` towards (positions, velocities) under force/torque limits."""
        n = len(joints)
        self._hot("setJointMotorControlArray")(
            body,
            list(joints),
            self._p.POSITION_CONTROL,
            targetPositions=list(positions),
            targetVelocities=list(velocities),
            forces=list(forces),
            positionGains=[kp] * n,
            velocityGains=[kd] * n,
        )

    def drive_joint(self, body: int, joint: int, position: float, force: float, max_velocity: float) -> None:
        """Position control of one joint under a force limit and a speed limit (a gripper finger)."""
        self._hot("setJointMotorControl2")(
            body, joint, self._p.POSITION_CONTROL, targetPosition=position, force=force, maxVelocity=max_velocity
        )

    def joint_states(self, body: int, joints: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        """(positions, velocities) of ``joints``."""
        states = self._hot("getJointStates")(body, list(joints))
        return np.array([s[0] for s in states]), np.array([s[1] for s in states])

    def base_velocity(self, body: int) -> tuple[np.ndarray, np.ndarray]:
        """A body's linear and angular velocity."""
        lin, ang = self._hot("getBaseVelocity")(body)
        return np.array(lin), np.array(ang)

    def link_parents(self, body: int) -> dict[int, int]:
        """Link index -> its parent link's index (-1: the base)."""
        return {j: self._p.getJointInfo(body, j)[16] for j in range(self._p.getNumJoints(body))}

    def collide_links(self, body: int, pairs: Sequence[tuple[int, int]], enable: bool) -> None:
        """Switch collisions between link pairs of ``body`` on or off (``setCollisionFilterPair``)."""
        fn = self._hot("setCollisionFilterPair")
        for a, b in pairs:
            fn(body, body, a, b, int(enable))

    def set_base_velocity(self, body: int, linear: Sequence[float], angular: Sequence[float] = (0, 0, 0)) -> None:
        """Set a body's linear and angular velocity (``resetBaseVelocity``)."""
        self._p.resetBaseVelocity(body, list(linear), list(angular))

    def touching(self, a: int, b: int, link_b: int | None = None) -> bool:
        """Whether ``a`` and ``b`` (link ``link_b`` of it) touch after the last step.

        A contact point at distance <= 0 (touching or penetrating): Bullet also keeps
        points of pairs a few millimetres apart (within its contact breaking
        threshold), which exert no force and are no contact.
        """
        kw = {} if link_b is None else {"linkIndexB": link_b}
        return any(c[8] <= 0.0 for c in self._hot("getContactPoints")(bodyA=a, bodyB=b, **kw))

    def save_state(self) -> int:
        """Keep the simulated state in memory (``saveState``); returns its id."""
        return self._p.saveState()

    def restore_state(self, state: int) -> None:
        """Bring back a state kept by :meth:`save_state` (the same bodies must exist)."""
        self._p.restoreState(stateId=state)

    def remove_state(self, state: int) -> None:
        """Forget a state kept by :meth:`save_state`."""
        self._p.removeState(state)

    def weld(self, parent: int, parent_link: int, child: int, pos: Sequence[float], quat: Sequence[float]) -> int:
        """A fixed constraint holding ``child`` at (pos, quat) in ``parent_link``'s frame; its id."""
        return self._p.createConstraint(
            parent, parent_link, child, -1, self._p.JOINT_FIXED, [0, 0, 0], list(pos), [0, 0, 0], list(quat)
        )

    def gear(self, body: int, joint_a: int, joint_b: int, ratio: float, max_force: float) -> int:
        """A gear constraint coupling two joints of ``body`` (``JOINT_GEAR``); its id."""
        c = self._p.createConstraint(body, joint_a, body, joint_b, self._p.JOINT_GEAR, [1, 0, 0], [0, 0, 0], [0, 0, 0])
        self._p.changeConstraint(c, gearRatio=ratio, erp=0.1, maxForce=max_force)
        return c

    def remove_constraint(self, constraint: int) -> None:
        """Remove a constraint made by :meth:`weld`."""
        self._p.removeConstraint(constraint)
