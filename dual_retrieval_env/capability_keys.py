"""What a capability map depends on: an arm's mount, and its place in a layout (keys only).

:class:`MountKey` names a measured map (:mod:`dual_retrieval_env.capability`), and
:class:`LayoutKey` one arm of a layout, whose map also leaves out the poses that
would touch another arm at standby. Both name the files the maps and masks are
stored in.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, replace

from dual_retrieval_env.scene import outer_side

__all__ = ["BASE_Z", "VERSION", "LayoutKey", "MountKey", "layout_key", "mount"]

#: Format version of the map; bump it when the measurement changes.
VERSION = 2
#: Default height of the arms' bases (m, the shelf floor is z = 0): their stands' tops.
#: Chosen by ``python benchmarks/layout_study.py`` (see :mod:`dual_retrieval_env.layout`).
BASE_Z = -0.40


@dataclass(frozen=True)
class MountKey:
    """What a map depends on: the base's distance from the opening and height, the shelf, the side.

    Attributes:
        base_y: Base y (m, the opening is y = 0).
        base_z: Base height (m, the shelf floor is z = 0).
        depth: Shelf depth (m); the back wall bounds the measured grid.
        height: Shelf height (m); the ceiling can meet the elbow.
        side: The arm's outer side (-1: -x, +1: +x), where its place-slot pedestals
            stand (:func:`dual_retrieval_env.scene.outer_side`). The elbow swings out
            over them when the hand reaches across to the other side, so a map
            measured for one side is wrong for the other: the two arms of the default
            layout have one map each.
    """

    base_y: float
    base_z: float
    depth: float
    height: float
    side: float = -1.0

    def __post_init__(self) -> None:
        if self.side not in (-1.0, 1.0):
            raise ValueError(f"MountKey.side must be -1 or +1, got {self.side!r}")

    def other_side(self) -> MountKey:
        """The same mount on the other side (the mirror image's key)."""
        return replace(self, side=-self.side)

    def digest(self) -> str:
        """A short stable hash naming the map's file."""
        text = json.dumps({"v": VERSION, **{k: round(v, 4) for k, v in self.__dict__.items()}}, sort_keys=True)
        return hashlib.sha1(text.encode()).hexdigest()[:12]

    def filename(self) -> str:
        """File name of the map for this mount."""
        return f"capability-{self.digest()}.npz"


def mount(scene, robot: int, base_z: float | None = None) -> MountKey:
    """The mount of a scene's robot (its base y, the base height, the shelf's size, its side)."""
    z = BASE_Z if base_z is None else base_z
    shelf = scene.shelf
    return MountKey(float(scene.robots[robot][1]), z, float(shelf.depth), float(shelf.height), outer_side(scene, robot))


@dataclass(frozen=True)
class LayoutKey:
    """One arm in a layout: its mount, its base x and where the other arms stand.

    The other arms wait at standby while this one picks, so a pose that would touch
    one of them is not capable in this layout (:func:`for_layout`).
    """

    mount: MountKey
    base_x: float
    others: tuple[tuple[float, float], ...]

    def filename(self) -> str:
        """File name of the layout's clearance mask."""
        text = json.dumps(
            {
                "m": self.mount.digest(),
                "x": round(self.base_x, 4),
                "o": [[round(a, 4), round(b, 4)] for a, b in self.others],
            }
        )
        return f"clearance-{hashlib.sha1(text.encode()).hexdigest()[:12]}.npz"


def layout_key(scene, robot: int) -> LayoutKey:
    """The :class:`LayoutKey` of a scene's robot."""
    others = tuple((float(x), float(y)) for r, (x, y) in enumerate(scene.robots) if r != robot)
    return LayoutKey(mount(scene, robot), float(scene.robots[robot][0]), others)
