"""Executing planned tasks, and checking two arms' simultaneous actions for contact.

:class:`Execution` is a base of :class:`~dual_retrieval_env.motion.MotionPlanner`:
:meth:`~Execution.execute` moves the bodies along a planned task and leaves the object
in its place slot; :meth:`~Execution.conflict` says whether two robots' actions,
started together, would touch (the sequencing layer then serialises them).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from dual_retrieval_env.motion import robots as rb
from dual_retrieval_env.motion.robots import Panda
from dual_retrieval_env.motion.separation import Separation
from dual_retrieval_env.motion.trajectory import TaskMotion, Trajectory
from dual_retrieval_env.sim.bodies import TABLE_Z
from dual_retrieval_env.sim.client import Sim
from dual_retrieval_env.world.scene import Scene

__all__ = ["Execution"]


class Execution:
    """Task execution and arm-arm conflict checks over the arms of one :class:`Sim`.

    Attributes:
        sim: The simulator.
        robots: Its arms.
        slots: Per robot, the object in each place slot (None when empty).
        placed: Per robot, how many objects it has placed this episode.
    """

    sim: Sim
    robots: list[Panda]
    slots: list[list[int | None]]
    placed: list[int]
    _separation: Separation | None
    _layout: tuple | None  # the (shelf, bases) of the scene _layouts were resolved for
    _layouts: list[rb.ArmLayout]

    def _arm_layouts(self, scene: Scene, fresh: bool = False) -> list[rb.ArmLayout]:
        """Every robot's :class:`~dual_retrieval_env.motion.robots.ArmLayout` in ``scene``'s layout.

        Resolved when the planner is reset with a scene (``fresh``) and reused for every
        task; resolved again only for a scene of another layout (a shelf or bases the
        planner was not reset with).
        """
        layout = (scene.shelf, scene.robots)
        if fresh or layout != self._layout:
            self._layout, self._layouts = layout, rb.arm_layouts(scene)
        return self._layouts

    def execute(self, scene: Scene, task: TaskMotion, on_sample: Callable[[], None] | None = None) -> None:
        """Move the bodies along the task's trajectories.

        The object ends upright in its place slot (a previous occupant of that slot
        is cleared away), the arm at standby. ``on_sample`` is called after every
        sample (for rendering); without it only the action end poses are applied.
        """
        if not task.ok:
            raise ValueError(f"cannot execute a failed task: {task.reason}")
        arm, body = self.robots[task.robot], self.sim.object_body(task.obj)
        for tr in task.actions:
            if tr.carry is not None and arm.attached is None:
                arm.set_q(tr.q[0])
                arm.attach(body, tr.carry_drop)
            samples = tr.q if on_sample is not None or self.sim.gui else tr.q[-1:]
            for q in samples:
                arm.set_q(q)
                if on_sample is not None:
                    on_sample()
            if tr.action == "place":
                arm.release()
        old = self.slots[task.robot][task.slot]
        if old is not None and old != task.obj:
            self.sim.remove_object(old)
        self.slots[task.robot][task.slot] = task.obj
        self.placed[task.robot] += 1
        sx, sy = self._arm_layouts(scene)[task.robot].slots[task.slot]
        self.sim.set_pose(body, (sx, sy, TABLE_Z + scene.objects[task.obj].height / 2))
        arm.reset()

    def conflict(
        self, a: Trajectory, b: Trajectory, offset: float = 0.0, span: tuple[float, float] | None = None
    ) -> bool:
        """Whether two robots' actions collide (arm vs arm), ``b`` started ``offset`` s after ``a``.

        Without ``span`` (synchronised steps: ``offset`` 0) both are sampled at the
        union of their time stamps and the shorter holds its last pose. With ``span``
        (continuous time) only the times ``span`` gives on ``a``'s clock are checked,
        the window in which both actions run: before and after it each arm does
        something else, which is checked on its own. Within a window, the samples are
        the union of both trajectories' stamps in it (each arm moves at most ``STEP``
        between its own) and the window's ends. Carried objects count as part of their
        arm. Samples at which the arms' bounding spheres are apart are certified and
        not queried.
        """
        if a.robot == b.robot:
            raise ValueError("conflict() compares two different robots")
        arm_a, arm_b = self.robots[a.robot], self.robots[b.robot]
        carried = {
            i: body for i in (a.carry, b.carry) if i is not None and (body := self.sim.object_body(i)) is not None
        }
        saved = {i: self.sim.get_pose(body) for i, body in carried.items()}
        try:
            for tr, arm in ((a, arm_a), (b, arm_b)):
                arm.set_q(tr.q[0])
                if tr.carry in carried:
                    arm.attach(carried[tr.carry], tr.carry_drop)
            times = _times(a.t, b.t, offset, span)
            qa, qb = a.at_times(times), b.at_times(times - offset)
            # Samples the separation certificates prove apart are not queried; an arm
            # that holds its pose (a wait, or an action already over) is not re-posed.
            apart = self._apart(arm_a, qa, arm_b, qb)
            posed_a = posed_b = None
            for i in np.flatnonzero(~apart):
                if posed_a is None or np.any(qa[i] != posed_a):
                    arm_a.set_q(qa[i])
                    posed_a = qa[i]
                if posed_b is None or np.any(qb[i] != posed_b):
                    arm_b.set_q(qb[i])
                    posed_b = qb[i]
                if self._arms_touch(arm_a, arm_b):
                    return True
            return False
        finally:
            for arm in (arm_a, arm_b):
                arm.reset()
            for i, (p, q) in saved.items():
                self.sim.set_pose(carried[i], p, q)

    def _apart(self, arm_a: Panda, qa: np.ndarray, arm_b: Panda, qb: np.ndarray) -> np.ndarray:
        """(T,) samples certified apart (:meth:`Separation.apart`); none without certificates."""
        if self._separation is None:
            return np.zeros(len(qa), dtype=bool)
        return self._separation.apart(arm_a, qa, arm_b, qb)

    def _arms_touch(self, arm_a: Panda, arm_b: Panda) -> bool:
        self.sim.counters["collision"] += 1
        parts_a = [arm_a.body] + ([arm_a.attached] if arm_a.attached is not None else [])
        parts_b = [arm_b.body] + ([arm_b.attached] if arm_b.attached is not None else [])
        return any(d < 0 for x in parts_a for y in parts_b if x != y for _, _, d in self.sim.closest(x, y, 0.0))


def _times(ta: np.ndarray, tb: np.ndarray, offset: float, span: tuple[float, float] | None) -> np.ndarray:
    """The sample times of :meth:`Execution.conflict` on ``a``'s clock."""
    if span is None:
        return np.union1d(ta, tb + offset)
    lo, hi = span
    stamps = np.concatenate([ta, tb + offset, [lo, hi]])
    return np.unique(stamps[(stamps >= lo) & (stamps <= hi)])
