"""Validate the T-graph against the motion layer, like for like (precision and recall).

For every (robot, present object) pair of sampled scenes, two verdicts are compared:

* T: the T-graph calls the pair accessible (``tgraph.accessible``);
* M: the motion layer can relocate it from some approach
  (``dual_retrieval_env.validation.motion_feasible``: the same fan of entry
  directions, vacated spots and the straight base approach for *every* pair,
  whatever the T-graph says).

Precision = |T & M| / |T| (how often an accessible pair really is pickable; its
complement is the false-access rate), recall = |T & M| / |M| (how many pickable
pairs the T-graph lets through; its complement is the false-block rate over the
pairs that matter, not over every blocked pair). False blocks are split by what
blocked them in the T-graph: ``reach`` (the capability map reaches the spot from no
direction), ``direction`` (the motion layer succeeded along a direction the
capability map refuses there), ``corridor`` (the map allows the direction, but the
corridors were hit).

    python benchmarks/validate_tgraph.py --scenes 10 --n-objects 12 20 --relocated 0 2 --workers 2
    python benchmarks/validate_tgraph.py --from-csv A.csv B.csv   # pooled report of stored runs
    python benchmarks/validate_tgraph.py --from-csv A.csv --rejudge-at 9c4e4c7   # a changed T-graph, same states

``--rejudge-at COMMIT`` judges the stored states again with this tree's T-graph and
keeps their motion verdicts (the motion layer never consults the T-graph), so a
change of the T-graph is measured on exactly the same pairs. COMMIT is the commit
whose sampler drew the scenes (the sampler rejects draws with the T-graph, so
another T-graph draws other scenes from the same seeds); it samples them again in a
temporary ``git worktree``.

``--relocated R`` (0 = the initial state) first relocates R objects by following
the relocation plan as an episode would: at each step the shorter plan's first
object that is not the target is taken out, and the plans are recomputed. Every
pair is written to ``--out`` (CSV) with both verdicts, the approach that worked
and the last failure's reason, for later analysis.
"""

from __future__ import annotations

import argparse
import collections
import csv
import json
import multiprocessing as mp
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from dual_retrieval_env import tgraph
from dual_retrieval_env.tgraph import corridor
from dual_retrieval_env.validation import motion_feasibility
from dual_retrieval_env.world.scene import Scene


@dataclass(frozen=True)
class State:
    """One scene state to validate: a sampled scene after some relocations."""

    n_objects: int
    relocated: int  # requested
    seed: int
    scene: Scene

    @property
    def actual(self) -> int:
        """Relocations actually made (fewer when the plan ran out before the target)."""
        return len(self.scene.removed)


def mid_episode(scene: Scene, relocated: int) -> Scene:
    """``scene`` after ``relocated`` steps of its shorter relocation plan.

    The plans are recomputed after every step, as in an episode; the target is
    never taken out, so fewer steps are made when only the target is left to pick.
    """
    for _ in range(relocated):
        plans = [p for p in (tgraph.relocation_plan(scene, r) for r in range(scene.num_robots)) if p]
        firsts = [next((o for o in p if o != scene.target), None) for p in sorted(plans, key=len)]
        nxt = next((o for o in firsts if o is not None), None)
        if nxt is None:
            break
        scene = scene.without(nxt)
    return scene


def states(n_scenes: int, ns: Iterable[int], relocated: Iterable[int], seed: int) -> list[State]:
    """Every (N, relocated, scene) state, scene k drawn with ``seed + k``."""
    out = []
    for n in ns:
        for k in range(n_scenes):
            base = Scene.sample(n, np.random.default_rng(seed + k))
            out += [State(n, r, seed + k, mid_episode(base, r)) for r in relocated]
    return out


# -- workers: one Sim per process ---------------------------------------------------
_EXECUTOR = None


def _planner(scene: Scene):
    """This process's motion planner, built once and reset with ``scene``."""
    global _EXECUTOR
    if _EXECUTOR is None:
        from dual_retrieval_env.mmas.executors import PlannedExecutor

        _EXECUTOR = PlannedExecutor(scene, speed=1.0)
    _EXECUTOR.reset(scene)
    return _EXECUTOR.planner


def _close() -> None:
    global _EXECUTOR
    if _EXECUTOR is not None:
        _EXECUTOR.close()
        _EXECUTOR = None


def classify(job: tuple[State, int]) -> tuple[list[dict], float]:
    """Both verdicts for every present object of one (state, robot); CPU seconds spent."""
    state, robot = job
    t0 = time.process_time()
    scene = state.scene
    planner = _planner(scene)
    access = tgraph.accessible(scene, robot)
    reach = tgraph.in_reach(scene, robot)
    base = np.asarray(scene.robots[robot], dtype=float)
    rows = []
    for o in sorted(scene.present):
        f = motion_feasibility(scene, robot, o, planner=planner, reset=False)
        x, y = scene.positions[o]
        rows.append(
            {
                "n_objects": state.n_objects,
                "relocated": state.relocated,
                "relocated_actual": state.actual,
                "seed": state.seed,
                "robot": robot,
                "obj": o,
                "is_target": o == scene.target,
                "x": round(float(x), 4),
                "y": round(float(y), 4),
                "radius": round(scene.objects[o].radius, 4),
                "height": round(scene.objects[o].height, 4),
                "dist": round(float(np.hypot(x - base[0], y - base[1])), 4),
                "in_reach": bool(reach[o]),
                "T": o in access,
                "M": f.feasible,
                "kind": f.kind,
                "map_ok": None
                if f.angle is None
                else bool(corridor.approach_ok(scene, robot, np.array([o]), np.deg2rad(np.array([f.angle])))[0, 0]),
                "angle": None if f.angle is None else round(f.angle, 1),
                "deviation": None if f.deviation is None else round(f.deviation, 1),
                "attempts": f.attempts,
                "reason": f.reason,
                "collision_checks": f.collision_checks,
                "removed": " ".join(map(str, sorted(scene.removed))),
            }
        )
    return rows, time.process_time() - t0


def block_cause(row: dict) -> str:
    """What made the T-graph block a pair the motion layer can do (see module docs)."""
    if not row["in_reach"]:
        return "reach"
    return "corridor" if row["map_ok"] else "direction"


def failure_kind(reason: str | None) -> str:
    """A failure reason without its object/segment details."""
    if not reason:
        return "?"
    return reason.split("(")[0].strip()


# -- report ------------------------------------------------------------------------
def _pct(a: int, b: int) -> str:
    return f"{a / b:.1%} ({a}/{b})" if b else "n/a (0/0)"


def summary(rows: list[dict]) -> dict:
    """Counts and rates of one (N, state) group."""
    t = sum(r["T"] for r in rows)
    m = sum(r["M"] for r in rows)
    tm = sum(r["T"] and r["M"] for r in rows)
    fb = collections.Counter(block_cause(r) for r in rows if r["M"] and not r["T"])
    fa = collections.Counter(failure_kind(r["reason"]) for r in rows if r["T"] and not r["M"])
    return {
        "pairs": len(rows),
        "T": t,
        "M": m,
        "TM": tm,
        "precision": _pct(tm, t),
        "recall": _pct(tm, m),
        "false_block": fb,
        "false_access": fa,
    }


def report(rows: list[dict]) -> str:
    """Markdown table per (N, state) and the confusion of the false verdicts."""
    groups = collections.defaultdict(list)
    for r in rows:
        groups[(r["n_objects"], r["relocated"])].append(r)
    lines = [
        "| N | state | pairs | T | M | T&M | precision T&M/T | recall T&M/M |",
        "|---|---|---|---|---|---|---|---|",
    ]
    details = []
    for (n, rel), g in sorted(groups.items()):
        s = summary(g)
        actual = sorted({r["relocated_actual"] for r in g})
        state = "initial" if rel == 0 else f"{rel} relocated" + ("" if actual == [rel] else f" (actual {actual})")
        lines.append(
            f"| {n} | {state} | {s['pairs']} | {s['T']} | {s['M']} | {s['TM']} | {s['precision']} | {s['recall']} |"
        )
        details.append(
            f"N={n} {state}: false blocks (M, not T) {sum(s['false_block'].values())} "
            f"{dict(sorted(s['false_block'].items()))}; false access (T, not M) "
            f"{sum(s['false_access'].values())} {dict(s['false_access'].most_common())}"
        )
    return "\n".join(lines + [""] + details)


def pooled(rows: list[dict]) -> str:
    """One line over all rows: precision, recall, and the false verdicts by robot and cause."""
    s = summary(rows)
    by_robot = collections.Counter(r["robot"] for r in rows if r["M"] and not r["T"])
    fa_robot = collections.Counter(r["robot"] for r in rows if r["T"] and not r["M"])
    return (
        f"pooled over {len(rows)} pairs: precision {s['precision']}, recall {s['recall']}; "
        f"false blocks by robot {dict(sorted(by_robot.items()))} and cause {dict(sorted(s['false_block'].items()))}; "
        f"false access by robot {dict(sorted(fa_robot.items()))}"
    )


def print_report(rows: list[dict]) -> None:
    """Print :func:`report`, then the :func:`pooled` line of each N."""
    print(report(rows))
    for n in sorted({r["n_objects"] for r in rows}):
        print(f"N={n} {pooled([r for r in rows if r['n_objects'] == n])}")


def read_csv(path: str) -> list[dict]:
    """Rows written by :func:`write_csv`, with the fields :func:`report` uses typed again."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        for k in ("n_objects", "relocated", "seed", "robot", "obj"):
            r[k] = int(r[k])
        for k in ("T", "M", "in_reach"):
            r[k] = r[k] == "True"
        r["map_ok"] = {"True": True, "False": False}.get(r["map_ok"])
        r["relocated_actual"] = int(r["relocated_actual"])
        r["reason"] = r["reason"] or None
    return rows


def write_csv(rows: list[dict], path: str) -> None:
    """Every pair with its verdicts, one row each."""
    if os.path.dirname(path):
        os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def run(jobs: list[tuple[State, int]], workers: int) -> tuple[list[dict], float]:
    """Classify every job (serially or on a Pool with one Sim per worker)."""
    rows, cpu = [], 0.0
    bar = tqdm(total=sum(len(s.scene.present) for s, _ in jobs), desc="pairs", unit="pair")
    if workers <= 1:
        try:
            results = map(classify, jobs)
            for r, c in results:
                rows += r
                cpu += c
                bar.update(len(r))
        finally:
            _close()
    else:
        with mp.get_context("spawn").Pool(workers) as pool:  # spawn: no pybullet state is forked
            for r, c in pool.imap_unordered(classify, jobs):
                rows += r
                cpu += c
                bar.update(len(r))
    bar.close()
    rows.sort(key=lambda r: (r["n_objects"], r["relocated"], r["seed"], r["robot"], r["obj"]))
    return rows, cpu


# -- re-judging stored states with another T-graph ----------------------------------
_DRAW = """
import json, sys
import numpy as np
from dual_retrieval_env.world.scene import Scene
keys = json.loads(sys.argv[1])
print(json.dumps({f"{n}:{s}": Scene.sample(n, np.random.default_rng(s)).to_dict() for n, s in keys}))
"""


def scenes_at(commit: str, rows: list[dict]) -> dict[tuple[int, int], Scene]:
    """The scenes of ``rows`` (by N and seed) as ``commit``'s sampler drew them.

    The sampler rejects draws with the T-graph, so a changed T-graph draws other
    scenes from the same seeds; the stored motion verdicts belong to the old ones.
    ``commit`` is checked out in a temporary ``git worktree`` and samples there.
    """
    root = Path(__file__).resolve().parents[1]
    keys = sorted({(int(r["n_objects"]), int(r["seed"])) for r in rows})
    with tempfile.TemporaryDirectory(prefix="rejudge-") as tmp:
        tree = Path(tmp) / "tree"
        subprocess.run(["git", "-C", str(root), "worktree", "add", "--detach", str(tree), commit], check=True)
        try:
            env = {**os.environ, "PYTHONPATH": str(tree)}
            out = subprocess.run(
                [sys.executable, "-c", _DRAW, json.dumps(keys)],
                env=env,
                cwd=tree,  # "-c" puts the working directory first on sys.path
                check=True,
                capture_output=True,
                text=True,
            ).stdout
        finally:
            subprocess.run(["git", "-C", str(root), "worktree", "remove", "--force", str(tree)], check=True)
    drawn = json.loads(out.strip().splitlines()[-1])
    return {(n, s): Scene.from_dict(drawn[f"{n}:{s}"]) for n, s in keys}


def rejudge(rows: list[dict], scenes: dict[tuple[int, int], Scene]) -> list[dict]:
    """``rows`` with this tree's T-graph verdict (``T``, ``in_reach``) on each stored state."""
    states_: dict[tuple, tuple] = {}
    out = []
    for row in rows:
        key = (int(row["n_objects"]), int(row["seed"]), row["removed"] or "")
        if key not in states_:
            scene = scenes[key[:2]]
            for o in map(int, key[2].split()):
                scene = scene.without(o)
            robots = range(scene.num_robots)
            states_[key] = ([tgraph.accessible(scene, r) for r in robots], [tgraph.in_reach(scene, r) for r in robots])
        access, reach = states_[key]
        robot, obj = int(row["robot"]), int(row["obj"])
        out.append({**row, "T": obj in access[robot], "in_reach": bool(reach[robot][obj])})
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=10, help="scenes per N (seeds seed..seed+K-1)")
    parser.add_argument("--n-objects", type=int, nargs="+", default=[12, 20])
    parser.add_argument("--relocated", type=int, nargs="+", default=[0, 2], help="0: initial state")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="results/validate_tgraph.csv")
    parser.add_argument(
        "--from-csv", nargs="+", metavar="CSV", help="report on stored CSVs (pooled over them) instead of measuring"
    )
    parser.add_argument(
        "--rejudge-at",
        metavar="COMMIT",
        help="with --from-csv: judge the stored states with this tree's T-graph (motion verdicts kept); "
        "COMMIT is the one whose sampler drew them",
    )
    args = parser.parse_args(argv)
    if args.from_csv:
        rows = [r for path in args.from_csv for r in read_csv(path)]
        print_report(rejudge(rows, scenes_at(args.rejudge_at, rows)) if args.rejudge_at else rows)
        return
    wall = time.perf_counter()
    todo = states(args.scenes, args.n_objects, args.relocated, args.seed)
    jobs = [(s, r) for s in todo for r in range(s.scene.num_robots)]
    rows, cpu = run(jobs, args.workers)
    wall = time.perf_counter() - wall
    print_report(rows)
    write_csv(rows, args.out)
    print(
        f"\n{len(rows)} pairs in {wall:.0f} s wall ({args.workers} workers): "
        f"{cpu / max(len(rows), 1):.2f} CPU s per pair; CSV: {args.out}"
    )


if __name__ == "__main__":
    main()
