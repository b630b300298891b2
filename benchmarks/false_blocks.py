"""Why the T-graph blocks pairs the motion layer can do: read validate_tgraph's CSV.

For every false block (M and not T) within reach, the straight entry corridor along
the approach that worked in motion is re-swept with the band model of
``dual_retrieval_env.corridor`` (fingers, hand, hanging wrist; numbers from
``tgraph.DEFAULT_GEOMETRY``), re-implemented here for one segment so that each hit
can be attributed to a band and compared with a flat-ended (rectangular) hand:

* ``yaw``: the approach that worked is further off the base bearing than ``max_yaw``;
* ``walls``: the bands meet a side/back wall and no object;
* ``end cap``: every hit is on a band's rounded end (a capsule), an obstacle a
  rectangle of the same width and length would miss: beside or just behind the
  grasped object;
* ``band``: a hit on the band's straight part.

    python benchmarks/false_blocks.py results/validate_tgraph.csv

A diagnostic: it mirrors the current default corridor model, so it goes stale when
that model changes; the verdicts come from the CSV.
"""

from __future__ import annotations

import collections
import csv
import sys

import numpy as np

from dual_retrieval_env import tgraph
from dual_retrieval_env.scene import Scene

G = tgraph.DEFAULT_GEOMETRY


def scene_of(row: dict, cache: dict) -> Scene:
    """The row's scene state: the sampled scene minus its removed objects."""
    key = (int(row["n_objects"]), int(row["seed"]))
    if key not in cache:
        cache[key] = Scene.sample(key[0], np.random.default_rng(key[1]))
    s = cache[key]
    for u in row["removed"].split():
        s = s.without(int(u))
    return s


def hits(s: Scene, o: int, angle: float) -> list[dict]:
    """Obstacles met by the entry corridor into ``o`` along ``angle`` (deg from +y)."""
    th = np.radians(angle)
    pos, d = s.positions, np.array([np.sin(th), np.cos(th)])
    q = pos[o]
    length = (q[1] + G.entry_offset) / max(np.cos(th), 1e-3)
    p = q - length * d
    gz, rc = float(G.grasp_height(s.heights[o])), s.radii[o]
    out = []
    for k in sorted(s.present - {o}):
        c, rk = pos[k], s.radii[k]
        along, lat = float((c - p) @ d), float(abs(d[0] * (c - q)[1] - d[1] * (c - q)[0]))
        tall = s.heights[k] >= gz - G.wrist_drop - G.margin
        bands = {  # name: (end of the band along the segment, half-width with margin, applies)
            "fingers": (length, rc + (G.finger_width if tall else 0) + G.margin, True),
            "hand": (length - G.finger_reach, G.hand_half_width + G.margin, tall),
            "wrist": (length - G.wrist_setback, G.wrist_half_width + G.margin, True),
        }
        for name, (end, half, applies) in bands.items():
            beyond = max(0.0, along - end)  # how far past the band's end the obstacle's centre is
            if applies and np.hypot(beyond, lat) < half + rk:  # the capsule corridor.py sweeps
                rect = np.hypot(beyond, max(0.0, lat - half)) < rk  # a flat-ended band
                out.append({"obj": k, "band": name, "end_cap_only": not rect,
                            "ahead": round(float((c - q) @ d), 3), "lateral": round(lat, 3)})
    return out


def walls_hit(s: Scene, o: int, angle: float) -> bool:
    """The hand band's end (finger_reach behind the grasp point) crosses a wall."""
    th = np.radians(angle)
    d = np.array([np.sin(th), np.cos(th)])
    hq = s.positions[o] - G.finger_reach * d
    half = G.hand_half_width + G.margin
    hx, hy = half * abs(d[1]), half * abs(d[0])
    w = s.shelf.width / 2
    return bool(hq[0] - hx < -w or hq[0] + hx > w or hq[1] + hy > s.shelf.depth)


def cause(row: dict, cache: dict) -> tuple[str, list[dict]]:
    """The false block's cause and the corridor hits along the approach that worked."""
    if row["in_reach"] != "True":
        return "reach", []
    s, o, angle = scene_of(row, cache), int(row["obj"]), float(row["angle"])
    h = hits(s, o, angle)
    if float(row["deviation"]) > G.max_yaw + 1e-6:
        return "yaw", h
    if not h:
        return ("walls" if walls_hit(s, o, angle) else "none found"), h
    return ("end cap" if all(x["end_cap_only"] for x in h) else "band"), h


def main(path: str) -> None:
    rows = [r for r in csv.DictReader(open(path)) if r["M"] == "True" and r["T"] == "False"]
    cache: dict = {}
    counts: collections.Counter = collections.Counter()
    for r in rows:
        c, h = cause(r, cache)
        counts[c] += 1
        print(f"{c:10s} N={r['n_objects']} seed={r['seed']} relocated={r['relocated']} robot={r['robot']} "
              f"obj={r['obj']} at ({r['x']}, {r['y']}) r={r['radius']} h={r['height']} dist={r['dist']} "
              f"via {r['kind']} {r['angle']} deg (yaw {r['deviation']}) removed=[{r['removed']}]")
        for x in h:
            print(f"           hit {x}")
    print(dict(counts.most_common()))


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "results/validate_tgraph.csv")
