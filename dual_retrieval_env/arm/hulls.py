"""The Panda's collision hulls in numpy: what pybullet collides, posed without pybullet.

Why: pybullet checks a configuration with one pose and one contact query (about 60 µs);
most configurations on a straight segment are far from everything, which a batched
numpy test of the hulls' separation can show for a whole segment at once
(:mod:`dual_retrieval_env.motion.separation`).

pybullet collides the convex hull of each link's collision mesh (``pybullet_data``'s
``franka_panda/meshes/collision``), inflated by a collision margin of 1 mm
(:data:`HULL_MARGIN`: its reported distances are the hull's true distance minus that,
``tests/test_separation.py``). :func:`hull_model` gives per collision link its hull's
vertices in the link's URDF frame, its principal axes (candidate separating axes) and
a bounding sphere. Links are those of :data:`~dual_retrieval_env.arm.kinematics.COLLISION_MESHES`,
posed by :func:`~dual_retrieval_env.arm.kinematics.all_link_frames`.

Self pairs: :data:`SELF_PAIRS` are the link pairs pybullet's self-collision reports
(``URDF_USE_SELF_COLLISION`` leaves out each link and its parent) that the validity
rule reads (not ``SELF_SKIP``).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from dual_retrieval_env.arm import kinematics

__all__ = ["HULL_MARGIN", "PARENT", "TABLE_N", "HullModel", "hull_model", "self_pairs", "support_bound"]

#: pybullet's collision margin around a mesh's convex hull (m).
HULL_MARGIN = 0.001
#: Cells per cube face edge of the support tables.
TABLE_N = 64
#: pybullet link index -> its parent link (-1 = the base), for the arm's links.
PARENT = {0: -1, 1: 0, 2: 1, 3: 2, 4: 3, 5: 4, 6: 5, 7: 6, 8: 7, 9: 8, 10: 8, 11: 8}


@dataclass(frozen=True)
class HullModel:
    """Every collision link's hull, in its URDF frame.

    Attributes:
        links: pybullet link indices.
        rows: Each link's row in :func:`~dual_retrieval_env.arm.kinematics.all_link_frames`.
        verts: (L, V, 3) hull vertices, padded to V by repeating a vertex (which
            changes no support value).
        axes: (L, 3, 3) principal axes of each hull, one per row.
        centre: (L, 3) bounding-sphere centres; radius: (L,) their radii.
        table: (L, 6, N, N) upper bounds on each hull's support about its centre,
            ``max_v (v - centre) . u``, over the directions u of each cell of a cube
            map (:func:`support_bound`).
    """

    links: tuple[int, ...]
    rows: np.ndarray
    verts: np.ndarray
    axes: np.ndarray
    centre: np.ndarray
    radius: np.ndarray
    table: np.ndarray

    def index(self, link: int) -> int:
        """Row of ``link`` in this model's arrays."""
        return self.links.index(link)


def _yawed(v: np.ndarray, yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return v @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]).T


@functools.cache
def hull_model() -> HullModel:
    """The Panda's hull model (built once per process from the meshes: about 0.2 s)."""
    from scipy.spatial import ConvexHull  # here: only the planned mode needs scipy

    hulls = []
    for mesh, yaw in kinematics.COLLISION_MESHES.values():
        v = _yawed(kinematics.mesh_vertices(mesh), yaw)
        hulls.append(v[ConvexHull(v).vertices])
    size = max(len(h) for h in hulls)
    verts = np.stack([np.vstack([h, np.repeat(h[:1], size - len(h), axis=0)]) for h in hulls])
    axes = np.stack([np.linalg.svd(h - h.mean(axis=0), full_matrices=False)[2] for h in hulls])
    centre = np.stack([(h.min(axis=0) + h.max(axis=0)) / 2 for h in hulls])
    radius = np.array([np.linalg.norm(h - c, axis=1).max() for h, c in zip(hulls, centre)])
    links = tuple(kinematics.COLLISION_MESHES)
    table = np.stack([_support_table(h - c, r) for h, c, r in zip(hulls, centre, radius)])
    return HullModel(links, np.array([link + 1 for link in links]), verts, axes, centre, radius, table)


def _cells(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Per cube-map cell (6, n, n): its centre direction (unit) and the largest distance
    from it to a direction in the cell (at one of the cell's corners: a cell is convex
    on the sphere)."""
    edges = np.linspace(-1.0, 1.0, n + 1)
    mids = (edges[:-1] + edges[1:]) / 2
    centres = np.empty((6, n, n, 3))
    reach = np.empty((6, n, n))
    for face in range(6):
        axis, sign = face // 2, 1.0 if face % 2 == 0 else -1.0
        others = [i for i in range(3) if i != axis]

        def direction(a, b, axis=axis, sign=sign, others=others):
            d = np.zeros(np.broadcast(a, b).shape + (3,))
            d[..., axis], d[..., others[0]], d[..., others[1]] = sign, a, b
            return d / np.linalg.norm(d, axis=-1, keepdims=True)

        a, b = np.meshgrid(mids, mids, indexing="ij")
        centres[face] = direction(a, b)
        far = np.zeros((n, n))
        for da in (0, 1):
            for db in (0, 1):
                ca, cb = np.meshgrid(edges[da : n + da], edges[db : n + db], indexing="ij")
                far = np.maximum(far, np.linalg.norm(direction(ca, cb) - centres[face], axis=-1))
        reach[face] = far
    return centres, reach


def _support_table(rel: np.ndarray, radius: float) -> np.ndarray:
    """(6, N, N) upper bounds of ``max_v rel_v . u`` over each cell's directions u.

    The support function of points within ``radius`` of the origin is
    ``radius``-Lipschitz in u, so its value at the cell centre plus ``radius`` times
    the cell's reach bounds it over the whole cell.
    """
    centres, reach = _cells(TABLE_N)
    return (centres @ rel.T).max(axis=-1) + radius * reach


def support_bound(table: np.ndarray, index: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Upper bounds on hulls' support about their centres along local directions.

    Args:
        table: (L, 6, N, N) a model's tables.
        index: (T,) which hull.
        u: (T, A, 3) unit directions in each hull's link frame.

    Returns:
        (T, A) bounds on ``max_v (v - centre) . u``.
    """
    n = table.shape[-1]
    x, y, z = u[..., 0], u[..., 1], u[..., 2]
    ax, ay, az = np.abs(x), np.abs(y), np.abs(z)
    on_x = (ax >= ay) & (ax >= az)  # the major axis (the first of equals)
    on_y = ~on_x & (ay >= az)
    major = np.where(on_x, x, np.where(on_y, y, z))
    face = np.where(on_x, 0, np.where(on_y, 2, 4)) + (major < 0)
    # The two other coordinates in increasing axis order, over the major one's magnitude.
    first = np.where(on_x, y, x)
    second = np.where(on_x | on_y, z, y)
    scale = np.abs(major)
    ia = np.clip(((first / scale + 1.0) * (n / 2)).astype(int), 0, n - 1)
    ib = np.clip(((second / scale + 1.0) * (n / 2)).astype(int), 0, n - 1)
    return table[index[:, None], face, ia, ib]


def self_pairs(skip: frozenset[tuple[int, int]]) -> list[tuple[int, int]]:
    """Link pairs (rows of :func:`hull_model`) pybullet reports and the rule reads, that can touch.

    Left out: ``skip``, parent and child, and the pairs :func:`_apart` proves never touch.
    """
    links = hull_model().links
    out = []
    for i, a in enumerate(links):
        for j in range(i + 1, len(links)):
            b = links[j]
            if PARENT.get(b) != a and PARENT.get(a) != b and (a, b) not in skip and not _apart(a, b):
                out.append((i, j))
    return out


#: A pair proven apart keeps at least this gap (m) at every joint value.
APART = 0.01


@functools.cache
def _apart(a: int, b: int) -> bool:
    """Whether links ``a`` < ``b`` stay ``APART`` over the one joint between them.

    Only pairs whose relative pose depends on one arm joint (link 6's hull against the
    hand: joint 7) or on the finger travel alone (link 7 against a finger) are tried.
    The joint is swept in steps of ``dq``; at each value the separating-axis gap over
    fixed directions bounds the distance from below, and between values no point of
    ``b`` moves more than ``lever * dq / 2`` relative to ``a``.
    """
    m = hull_model()
    joints = [j for j in range(a + 1, min(b, 6) + 1)]
    fingers = b in (9, 10)
    if len(joints) + fingers != 1:
        return False
    rng = np.random.default_rng(0)
    dirs = rng.normal(size=(100, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    q = np.zeros((1, 7))
    if fingers:
        values, dq, lever = np.linspace(0.0, 0.04, 41), 0.04 / 40, 1.0
        frames = np.stack([kinematics.all_link_frames(q, v)[0] for v in values])
    else:
        j = joints[0]
        lo, hi = -np.pi, np.pi
        values = np.linspace(lo, hi, 315)
        dq = (hi - lo) / 314
        qs = np.zeros((len(values), 7))
        qs[:, j] = values
        frames = kinematics.all_link_frames(qs, 0.04)
        rel = np.linalg.inv(frames[0, j + 1]) @ frames[0, b + 1]  # b in joint j's child frame
        vb = m.verts[m.index(b)] @ rel[:3, :3].T + rel[:3, 3]
        lever = float(np.hypot(vb[:, 0], vb[:, 1]).max())
    ia, ib = m.index(a), m.index(b)
    fa, fb = frames[:, a + 1], frames[:, b + 1]
    va = np.einsum("kij,vj->kvi", fa[:, :3, :3], m.verts[ia]) + fa[:, None, :3, 3]
    vb = np.einsum("kij,vj->kvi", fb[:, :3, :3], m.verts[ib]) + fb[:, None, :3, 3]
    pa, pb = va @ dirs.T, vb @ dirs.T
    gap = np.maximum(pb.min(axis=1) - pa.max(axis=1), pa.min(axis=1) - pb.max(axis=1)).max(axis=1)
    return bool(gap.min() - lever * dq / 2 > APART)
