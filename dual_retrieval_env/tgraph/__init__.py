"""Traversability graph (T-graph) and object rearrangement planning (ORP).

Pure geometry: numpy, numba and networkx, no simulator. The T-graph (Nam et al.) has one
node per object, relocated objects included (their spots become free waypoints),
plus one node per robot at its entry point in front of the opening. An edge (i, j)
means the end-effector, carrying an object, can move along the segment i-j without
touching any other present object or the shelf walls (the corridor surrogate of
:mod:`dual_retrieval_env.tgraph.corridor`). Robot r can pick object o (access) when a path
from r's node reaches o whose inner nodes are all vacated spots, o is within r's
reach, (r, o) has not failed in motion planning, and the arm can hold every hop's
direction: a side grasp keeps the hand's yaw along the direction of travel, and the
robot's measured capability map (:mod:`dual_retrieval_env.arm.capability`) says where it
can hold which yaw (:func:`~dual_retrieval_env.tgraph.hops.hop_ok`). So a robot
travels its view of the graph outward, as a directed graph.

Relocation plans (minimum constraint removal)
---------------------------------------------
A robot's relocation plan O_R is the path from its node to the target whose
corridors touch the fewest present objects: the objects at its inner nodes *and*
the objects its corridors sweep through (their "blockers"), ties to the shortest
Euclidean length. Counting only inner nodes (every edge clear of everything else)
is far too strict for the Panda's 0.21 m hand: a target in dense clutter then has
either one blocker or no path at all, so most dense draws were rejected and the
plans that were left held 2.4 objects at N = 20 where the paper's hold 4.0.
Counting blockers is the minimum-constraint-removal view of the same graph (each
blocker is counted once per edge it blocks, an upper bound on the exact MCR count,
which is NP-hard). Blockers are taken in the order the path meets them, nearest
the robot first.

A plan must also be executable by the team: each object must be accessible to some
robot once the earlier ones are gone (the allocation decides which robot takes it;
any robot within reach may clear a blocker). The blocker order is replayed against
:func:`accessible`, taking at every turn the first remaining object some robot can
pick (a later one may become accessible sooner, and the target may become accessible
before every blocker is gone); when none can be picked, a one-step lookahead chooses.
When the replay gets stuck, the plan falls back to the strict path (every hop clear),
which its own robot can execute by construction; with neither, the robot has no plan.

How it is computed
------------------
A scene's geometry (every object present) is computed once: every corridor between two
objects and every entry corridor of the fan is swept, every grasp posed, every hop's
direction looked up in the capability maps. A state of that geometry (some objects
relocated, some pairs failed) then only changes which objects are present, so the
geometry is kept as object sets (:mod:`~dual_retrieval_env.tgraph.sets`: bit k is
object k, one machine word up to 64 objects): each corridor's blockers, each entry's,
each hop grasp's (:mod:`~dual_retrieval_env.tgraph.tables`). A corridor is usable in a
state when its blockers miss the present objects. Access, the minimum-blocker search,
its replay and the strict path are compiled loops over those sets
(:mod:`~dual_retrieval_env.tgraph.state_kernels`), as are the sweeps and the grasps
themselves (:mod:`~dual_retrieval_env.tgraph.geometry_kernels`), and every answer is
memoised per geometry and state. numba loads on the first query, and compiles once per
checkout (its disk cache). ``tests/reference_tgraph.py`` (networkx) and
``tests/reference_geometry.py`` (numpy) keep the computations the kernels replaced;
``benchmarks/tgraph_equivalence.py`` and the tests compare them on random states.

Modules, each importing only those above it in this list:

* :mod:`~dual_retrieval_env.tgraph.sets`: object sets as bit masks;
  :mod:`~dual_retrieval_env.tgraph.geometry_kernels`,
  :mod:`~dual_retrieval_env.tgraph.state_kernels`: the compiled loops;
* :mod:`~dual_retrieval_env.tgraph.corridor`: the arm's geometry, its corridor bands;
* :mod:`~dual_retrieval_env.tgraph.entry_fan`: the entry fan and the grasp footprint;
* :mod:`~dual_retrieval_env.tgraph.graph`: corridor sweeps, the strict graph (networkx,
  :func:`build`);
* :mod:`~dual_retrieval_env.tgraph.hops`: the wrist's hop table, the hops' grasps;
* :mod:`~dual_retrieval_env.tgraph.tables`: a geometry's corridors as sets of
  blockers, its states as sets, the memo of their answers;
* :mod:`~dual_retrieval_env.tgraph.access`: access queries, access and approach paths;
* :mod:`~dual_retrieval_env.tgraph.blockers`: the minimum-blocker search over the
  blocked graph, its replay, the strict fallback: relocation plans.
"""

from __future__ import annotations

from dual_retrieval_env.tgraph import tables
from dual_retrieval_env.tgraph.access import access_path, accessible, approach_paths, approach_points, entry_access
from dual_retrieval_env.tgraph.blockers import plans, plans_and_access, relocation_plan
from dual_retrieval_env.tgraph.corridor import DEFAULT_GEOMETRY, ArmGeometry, in_reach
from dual_retrieval_env.tgraph.graph import OBJECT_COST, build, entry_points, robot_node
from dual_retrieval_env.world import memo

__all__ = [
    "ArmGeometry",
    "DEFAULT_GEOMETRY",
    "OBJECT_COST",
    "access_path",
    "accessible",
    "approach_paths",
    "approach_points",
    "build",
    "clear_caches",
    "entry_access",
    "entry_points",
    "in_reach",
    "plans",
    "plans_and_access",
    "relocation_plan",
    "robot_node",
]


def clear_caches() -> None:
    """Forget every cached sweep, graph, view and plan, and the tables handed in and not
    yet taken (:func:`~dual_retrieval_env.tgraph.tables.provide`): benchmarks time cold builds.
    Scenes, tables and memoised answers held elsewhere (a policy's, the env's) stay valid."""
    memo.clear()
    tables.forget()
