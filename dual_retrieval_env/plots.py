"""Figures: a top view of a scene with its T-graph and plans, and a Gantt chart.

matplotlib is imported lazily with the Agg backend, so headless machines work.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from dual_retrieval_env import tgraph
from dual_retrieval_env.world.scene import Scene

if TYPE_CHECKING:  # pragma: no cover
    from dual_retrieval_env.mmas.schedule import Schedule

#: One colour per robot (the paper draws r1 red and r2 blue).
ROBOT_COLOURS = ("tab:red", "tab:blue", "tab:green", "tab:purple")
ACTION_COLOURS = {"pick": "tab:orange", "standby": "0.75", "place": "tab:green"}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def plot_scene(scene: Scene, out: str | Path | None = None, ax=None, show_graph: bool = True):
    """Top view: shelf, objects (target red), T-graph edges and each robot's plan.

    Args:
        scene: The scene to draw.
        out: If given, save the figure there (PNG).
        ax: An existing matplotlib axis, or None for a new figure.
        show_graph: Draw the T-graph edges in grey.

    Returns:
        The matplotlib axis.
    """
    plt = _pyplot()
    if ax is None:
        _, ax = plt.subplots(figsize=(9, 6))
    hw, depth = scene.shelf.width / 2, scene.shelf.depth
    ax.add_patch(plt.Rectangle((-hw, 0), 2 * hw, depth, fill=False, lw=2, color="k"))
    entries = tgraph.entry_points(scene)
    pos = np.vstack([scene.positions, entries])
    graph = tgraph.build(scene)
    if show_graph:
        for u, v, data in graph.edges(data=True):
            a = data.get("entry", pos[u]) if u >= scene.n_objects else pos[u]
            b = data.get("entry", pos[v]) if v >= scene.n_objects else pos[v]
            ax.plot([a[0], b[0]], [a[1], b[1]], color="0.8", lw=0.6, zorder=1)
    for k, o in enumerate(scene.objects):
        present = k in scene.present
        colour = "red" if k == scene.target else ("0.55" if present else "white")
        alpha = 1.0 if present else 0.5
        ax.add_patch(plt.Circle((o.x, o.y), o.radius, color=colour, ec="k", lw=0.8, alpha=alpha, zorder=3))
        ax.annotate(str(k), (o.x, o.y), ha="center", va="center", fontsize=7, zorder=4)
    for r, plan in enumerate(tgraph.plans(scene)):
        colour = ROBOT_COLOURS[r % len(ROBOT_COLOURS)]
        bx, by = scene.robots[r]
        ax.plot(bx, by, "s", color=colour, ms=12, label=f"robot {r}: plan {plan}")
        if plan:
            path = tgraph.access_path(scene, r, plan[0])
            pts = np.vstack([path, scene.positions[plan[1:]]]) if path is not None else scene.positions[plan]
            ax.plot(pts[:, 0], pts[:, 1], color=colour, lw=2.5, alpha=0.7, zorder=2)
    ax.set_aspect("equal")
    ax.set_xlim(-hw - 0.15, hw + 0.15)
    ax.set_ylim(min(y for _, y in scene.robots) - 0.1, depth + 0.08)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m), into the shelf")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title("T-graph (grey) and relocation plans")
    if out is not None:
        ax.figure.savefig(out, dpi=120, bbox_inches="tight")
    return ax


def plot_gantt(schedule: Schedule, out: str | Path | None = None, ax=None):
    """Gantt chart of an MMAS schedule: one lane per robot, like the paper's Fig. 4.

    Returns:
        The matplotlib axis.
    """
    plt = _pyplot()
    if ax is None:
        _, ax = plt.subplots(figsize=(10, 2 + 0.6 * schedule.num_robots))
    for robot, kind, obj, start, end in schedule.gantt():
        ax.barh(robot, end - start, left=start, color=ACTION_COLOURS[kind], edgecolor="k", height=0.6)
        if kind != "standby":
            ax.text((start + end) / 2, robot, f"{kind} o{obj}", ha="center", va="center", fontsize=7)
    t = 0.0
    for step in schedule.steps:
        t += step.duration
        ax.axvline(t, color="0.85", lw=0.5, zorder=0)
    ax.set_yticks(range(schedule.num_robots), [f"robot {r}" for r in range(schedule.num_robots)])
    ax.invert_yaxis()
    ax.set_xlabel("time (s)")
    ax.set_title(f"MMAS schedule, makespan {schedule.makespan:.1f} s")
    handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in ACTION_COLOURS.values()]
    ax.legend(handles, list(ACTION_COLOURS), loc="lower right", fontsize=8)
    if out is not None:
        ax.figure.savefig(out, dpi=120, bbox_inches="tight")
    return ax
