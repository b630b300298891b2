"""The broadphase focus of planning queries, as methods of :class:`~dual_retrieval_env.sim.client.Sim`.

Sim layer. While one arm plans, only the pairs with a collider of the moving set (the
arm and its carried object) are read; collision filter groups let Bullet compute just
those (:meth:`FocusCalls.focus_collisions`), and :meth:`FocusCalls.unfocus_collisions`
restores Bullet's defaults before anything else (dynamics, renders) sees the world.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any


class FocusCalls:
    """Collision-filter focus of :class:`~dual_retrieval_env.sim.client.Sim` (a mixin over its client).

    Uses the Sim's ``_filters``, ``_pairs_off``, ``_world_version``, ``_focus_key`` and
    ``_robots`` (set up by ``Sim.__init__``).
    """

    _filters: dict[tuple[int, int], tuple[int, int]]
    _pairs_off: set[tuple[int, int, int]]
    _world_version: int
    _focus_key: tuple | None
    _robots: Any

    def _hot(self, name: str): ...  # provided by Sim

    # Bullet's default filters: a collider with mass is in group 1 (DefaultFilter) and
    # meets everything; a massless one (shelf, tables, an arm's fixed base) is in group
    # 2 (StaticFilter) and meets everything but group 2, so static pairs are skipped.
    # While one arm plans, the pairs that matter are those with a collider of the
    # moving set (the arm and its carried object): every other pair -- a cylinder on
    # the shelf floor, two neighbouring cylinders, the waiting arm's own links -- is
    # computed by performCollisionDetection and never read. The focus groups keep
    # exactly the moving set's pairs Bullet computes by default and drop the rest.
    _MOVING_DYNAMIC, _MOVING_STATIC, _OTHER_DYNAMIC, _OTHER_STATIC = 4, 8, 1, 2
    _FOCUS_FILTERS = {  # (in the moving set, massless) -> (group, mask)
        # moving, with mass: meets everything (as by default)
        (True, False): (_MOVING_DYNAMIC, _MOVING_DYNAMIC | _MOVING_STATIC | _OTHER_DYNAMIC | _OTHER_STATIC),
        # moving, massless (an arm's fixed base): meets what has mass (as by default)
        (True, True): (_MOVING_STATIC, _MOVING_DYNAMIC | _OTHER_DYNAMIC),
        # still, with mass: meets only the moving set
        (False, False): (_OTHER_DYNAMIC, _MOVING_DYNAMIC | _MOVING_STATIC),
        # still, massless: meets only the moving set's colliders with mass
        (False, True): (_OTHER_STATIC, _MOVING_DYNAMIC),
    }
    _DEFAULT_FILTERS = {False: (1, -1), True: (2, -3)}  # Bullet's defaults by "massless"

    def _world_changed(self, removed: int | None = None) -> None:
        """A body was created (or ``removed``): collider lists and the focus must be recomputed."""
        if removed is not None:  # pybullet may hand its id to the next body created
            self._filters = {k: v for k, v in self._filters.items() if k[0] != removed}
            self._pairs_off = {k for k in self._pairs_off if k[0] != removed}
        self._world_version += 1
        self._focus_key = None

    def _live_colliders(self) -> dict[int, list[tuple[int, bool]]]:
        """Per live body, its links (base -1 included) and whether each is massless.

        Read afresh every time (a few dozen calls, twice or three times per task):
        pybullet may give a removed body's id to a new one, so nothing cached about a
        body id can be trusted, and a wrong "massless" would restore a wrong default.
        """
        p = self._hot
        info = p("getDynamicsInfo")
        live = [p("getBodyUniqueId")(i) for i in range(p("getNumBodies")())]
        return {b: [(link, info(b, link)[0] == 0.0) for link in range(-1, p("getNumJoints")(b))] for b in live}

    def focus_collisions(self, moving: Sequence[int], unread_self_pairs: Iterable[tuple[int, int]] = ()) -> None:
        """Let the broadphase pair only colliders of ``moving`` with the rest of the world.

        The contacts of the ``moving`` bodies after ``performCollisionDetection`` are
        the same pairs as without the focus (see the comment above); pairs of two other
        bodies are no longer computed. Idempotent and cheap when nothing changed.
        Undo with :meth:`unfocus_collisions` before stepping dynamics.

        Args:
            moving: The bodies whose contacts will be read.
            unread_self_pairs: Link pairs of an arm whose contacts the caller ignores
                (links that always touch): they are not computed either, on any arm
                (:meth:`load_robot`). An always-touching pair costs Bullet a
                penetration depth at every query. The first focus call with pairs
                switches them off until :meth:`unfocus_collisions`.
        """
        key = (tuple(moving), self._world_version, self._hot("getNumBodies")())
        if key != self._focus_key:
            moving_set = set(moving)
            self._apply_filters(lambda b, static: self._FOCUS_FILTERS[(b in moving_set, static)])
            self._focus_key = key
        if unread_self_pairs and not self._pairs_off:
            # Every arm's: once switched back on (unfocus), a pair overrides the groups.
            pair_filter = self._hot("setCollisionFilterPair")
            for body in self._robots:
                for a, b in unread_self_pairs:
                    pair_filter(body, body, a, b, 0)
                    self._pairs_off.add((body, a, b))

    def unfocus_collisions(self) -> None:
        """Restore Bullet's default collision filters of every collider the focus changed.

        Self pairs switched off are switched back on, which for a robot loaded with
        ``URDF_USE_SELF_COLLISION`` is what its default filters do (parent-child pairs
        stay excluded: Bullet's dispatcher skips them, not the filter).
        """
        pair_filter = self._hot("setCollisionFilterPair")
        for body, a, b in self._pairs_off:
            pair_filter(body, body, a, b, 1)
        self._pairs_off = set()
        if self._filters:
            self._apply_filters(lambda b, static: self._DEFAULT_FILTERS[static])
        self._filters = {}
        self._focus_key = None

    def _apply_filters(self, rule) -> None:
        """Set every live collider's (group, mask) to ``rule(body, massless)`` where it differs."""
        set_filter = self._hot("setCollisionFilterGroupMask")
        for b, links in self._live_colliders().items():
            for link, static in links:
                want = rule(b, static)
                if self._filters.get((b, link), self._DEFAULT_FILTERS[static]) != want:
                    set_filter(b, link, *want)
                    self._filters[(b, link)] = want
