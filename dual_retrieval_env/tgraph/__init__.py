"""Traversability graph (T-graph) and object rearrangement planning (ORP).

Pure geometry: numpy and networkx, no simulator. The T-graph (Nam et al.) has one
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

Modules, each importing only those above it in this list:

* :mod:`~dual_retrieval_env.tgraph.graph`: corridor sweeps, the strict graph;
* :mod:`~dual_retrieval_env.tgraph.hops`: the wrist's hop table, the hops' grasps,
  robot views;
* :mod:`~dual_retrieval_env.tgraph.access`: access queries and approach paths;
* :mod:`~dual_retrieval_env.tgraph.blockers`: the minimum-blocker search over the
  blocked graph, its replay, the strict fallback: relocation plans.
"""

from __future__ import annotations

from dual_retrieval_env.tgraph.access import access_path, accessible, approach_paths, approach_points, entry_access
from dual_retrieval_env.tgraph.blockers import plans, relocation_plan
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
    "relocation_plan",
    "robot_node",
]


def clear_caches() -> None:
    """Forget every cached sweep, graph, view and plan (benchmarks time cold builds)."""
    memo.clear()
