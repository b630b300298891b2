"""Separation certificates against the plain contact check, on real planned episodes.

Four measurements of the certificates (each prints one line), and two of what they
rest on:

1. ``verdicts``: every segment the planner checks in fine (``first_hit`` after a
   passing coarse pass, at least ``MIN_CERTIFIED`` samples) is given to the planner's
   :class:`~dual_retrieval_env.motion.separation.Separation` and every sample is
   checked plainly as well: certified samples, false certificates (certified but
   rejected by the plain check: must be 0) and the certifier's time per sample.
2. ``ab``: each such fine pass run twice, with and without certificates, in
   alternating order, on the spot: the same verdicts, the contact queries and the
   seconds of each.
3. ``kernel``: the compiled surplus on the same fine passes: its cost per sample, and
   the first call's time (numba's compilation on a fresh checkout, its load from the
   disk cache after). Its agreement with the numpy reference is a test
   (``tests/test_separation.py``), not measured here.
4. ``episodes``: whole planned episodes with and without certificates (see
   :func:`episodes`).
5. ``contacts``: what ``performCollisionDetection`` + ``getContactPoints`` report for a
   cylinder planted at known gaps from a box body and from the arm's hand, at the
   default contact breaking threshold and a raised one, against ``getClosestPoints``
   (the contact rule of :mod:`dual_retrieval_env.motion`'s module docs).
6. ``lever``: the largest distance of any collision-mesh vertex of the arm, or of the
   largest carried cylinder, from each joint axis it moves with, over random
   configurations, against ``LEVER`` (the bound the ``STEP`` sampling and the
   certificates' coverage between samples rest on).

    python -m benchmarks.separation_probe verdicts ab kernel episodes --n-objects 20 --steps 4 --seeds 2
    python -m benchmarks.separation_probe contacts lever
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import dual_retrieval_env  # noqa: F401
from benchmarks.common import sample_scene
from dual_retrieval_env.motion import segments

#: The planner's own fine-pass function (the probes patch ``segments.first_hit``).
FIRST_HIT = segments.first_hit


def _record(n_objects: int, steps: int, seeds: int, visit) -> None:
    """Run planned episodes (random masked actions) and call ``visit(check, pts)`` on every
    segment ``first_hit`` checks in fine (its coarse pass passed), before the planner's own
    call. The probe's queries are taken off the collision counter again, so RRTConnect's
    budget, and the episodes, are the planner's."""
    first_hit = segments.first_hit

    def spy(check, pts, stride=segments.COARSE_STRIDE, clear=None):
        if getattr(check, "cleared", None) is not None and len(pts) >= segments.MIN_CERTIFIED:
            sim = check.arm.sim
            count = sim.counters["collision"]
            if segments._coarse_pass(check, pts, stride)[0] is None:
                visit(check, pts)
            sim.counters["collision"] = count
        return first_hit(check, pts, stride, clear)

    segments.first_hit = spy
    try:
        for seed in range(seeds):
            env = gym.make("DualRetrieval-v0", n_objects=n_objects, motion="planned")
            env.reset(seed=seed)
            rng = np.random.default_rng(seed)
            for _ in range(steps):
                mask = env.unwrapped.action_masks()
                _, _, term, trunc, _ = env.step(int(rng.choice(np.flatnonzero(mask))))
                if term or trunc:
                    break
            env.close()
    finally:
        segments.first_hit = first_hit


def verdicts(n_objects: int, steps: int, seeds: int) -> str:
    """Certified samples, false certificates and the certifier's cost (see the module docs)."""
    stats = {"samples": 0, "certified": 0, "false": 0, "carried": 0, "certified_carried": 0, "seconds": 0.0}

    def visit(check, pts):
        arm, sep = check.arm, check._separation
        t = time.perf_counter()
        ok = sep.clear(arm, pts, check.excluded, check._carry_free)
        stats["seconds"] += time.perf_counter() - t
        plain = np.array([check(q) for q in pts])
        stats["samples"] += len(pts)
        stats["certified"] += int(ok.sum())
        stats["false"] += int((ok & ~plain).sum())
        if arm.attached is not None:
            stats["carried"] += len(pts)
            stats["certified_carried"] += int(ok.sum())

    _record(n_objects, steps, seeds, visit)
    n = max(stats["samples"], 1)
    return (
        f"N = {n_objects}, {seeds} seed(s) x {steps} steps: {n} samples of fine passes, certified "
        f"{stats['certified']} ({100 * stats['certified'] / n:.1f} %), false certificates {stats['false']}, "
        f"carrying {stats['carried']} (certified {stats['certified_carried']}), "
        f"certifier {1e6 * stats['seconds'] / n:.1f} us per sample"
    )


def ab(n_objects: int, steps: int, seeds: int) -> str:
    """Each fine pass timed plain and certified, in alternating order (see the module docs)."""
    seconds, queries, segs, same = {True: 0.0, False: 0.0}, {True: 0, False: 0}, [0], [True]

    def visit(check, pts):
        sim = check.arm.sim
        if not segs[0]:  # one-time costs (the hull model, numba's compiled kernel) are not timed
            FIRST_HIT(check, pts)
        out = {}
        order = (False, True) if segs[0] % 2 else (True, False)
        for certified in order:
            clear = None if certified else np.zeros(len(pts), dtype=bool)
            c0 = sim.counters["collision"]
            t = time.perf_counter()
            out[certified] = FIRST_HIT(check, pts, clear=clear)[0]
            seconds[certified] += time.perf_counter() - t
            queries[certified] += sim.counters["collision"] - c0
        same[0] &= out[True] == out[False]
        segs[0] += 1

    _record(n_objects, steps, seeds, visit)
    assert same[0], "verdicts differ"
    a, b = seconds[False], seconds[True]
    return (
        f"N = {n_objects}, {seeds} seed(s) x {steps} steps: {segs[0]} fine passes, same verdicts; queries plain "
        f"{queries[False]:,}, certified {queries[True]:,}; seconds plain {a:.3f}, certified {b:.3f}: "
        f"{a / max(b, 1e-9):.2f}x"
    )


def kernel(n_objects: int, steps: int, seeds: int) -> str:
    """The compiled surplus on the fine passes: its cost per sample, and its first call's time."""
    stats = {"n": 0, "calls": 0, "compiled": 0.0}

    def visit(check, pts):
        arm, sep = check.arm, check._separation
        t = time.perf_counter()
        sep.surplus(arm, pts, check.excluded, check._carry_free)
        stats["compiled"] += time.perf_counter() - t
        stats["n"] += len(pts)
        stats["calls"] += 1

    _record(n_objects, steps, seeds, visit)
    n = max(stats["n"], 1)
    return (
        f"N = {n_objects}: {stats['calls']} fine passes, {n} samples: us per sample {1e6 * stats['compiled'] / n:.1f}; "
        f"first call in a fresh process: {_first_call(cache=None):.1f} s with an empty numba cache (compiling), "
        f"{_first_call(cache=_CACHE):.1f} s with a warm one"
    )


_CACHE = None  # a numba cache directory shared by the two warm-cache runs of _first_call
_FIRST_CALL = """
import time
t = time.perf_counter()
import numpy as np
from dual_retrieval_env.motion.separation import Separation
from dual_retrieval_env.motion.robots import Panda
from dual_retrieval_env.sim.client import Sim
sim = Sim()
arm = Panda(sim, 0, (0.3, -0.4))
sep = Separation(sim, [arm])
sep.model
t = time.perf_counter()
sep.surplus(arm, np.tile(arm.standby_q, (4, 1)), frozenset(), None)
print(time.perf_counter() - t)
"""


def _first_call(cache: str | None) -> float:
    """Seconds of the first compiled surplus in a new process (numba's cache: a fresh temporary one if None)."""
    import os
    import subprocess
    import sys
    import tempfile

    global _CACHE
    if cache is None or _CACHE is None:
        _CACHE = tempfile.mkdtemp(prefix="numba-cache-")
    env = dict(os.environ, NUMBA_CACHE_DIR=_CACHE)
    out = subprocess.run([sys.executable, "-c", _FIRST_CALL], env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def episodes(n_objects: int, steps: int, seeds: int, reps: int = 2) -> str:
    """Whole planned episodes with and without certificates, alternating, in one process.

    The same seeds and random masked actions on both sides (the same episodes: the
    certificates change no verdict); CPU seconds of ``env.step`` (planning, timing,
    execution) per step, the best of ``reps`` per side.
    """
    from dual_retrieval_env.motion import MotionPlanner

    defaults = MotionPlanner.__init__.__kwdefaults__
    best = {True: np.inf, False: np.inf}
    steps_made = {}
    try:
        for rep in range(reps):
            for certified in (True, False) if rep % 2 else (False, True):
                defaults["separation"] = certified
                seconds, made = 0.0, 0
                for seed in range(seeds):
                    env = gym.make("DualRetrieval-v0", n_objects=n_objects, motion="planned")
                    env.reset(seed=seed)
                    env.unwrapped.action_masks()
                    rng = np.random.default_rng(seed)
                    for _ in range(steps):
                        mask = env.unwrapped.action_masks()
                        t = time.process_time()
                        _, _, term, trunc, _ = env.step(int(rng.choice(np.flatnonzero(mask))))
                        seconds += time.process_time() - t
                        made += 1
                        if term or trunc:
                            break
                    env.close()
                best[certified] = min(best[certified], seconds)
                steps_made[certified] = made
    finally:
        defaults["separation"] = True
    assert steps_made[True] == steps_made[False]
    a, b = best[False], best[True]
    return (
        f"N = {n_objects}, {seeds} seed(s) x {steps} steps ({steps_made[True]} made), best of {reps}: CPU s per step "
        f"plain {a / steps_made[True]:.3f}, certified {b / steps_made[True]:.3f}: {a / b:.2f}x"
    )


def contacts() -> list[str]:
    """Reported contacts and getClosestPoints at planted gaps (box body, arm hand)."""
    from dual_retrieval_env.motion import robots as R
    from dual_retrieval_env.sim.client import Sim
    from dual_retrieval_env.world.scene import DEFAULT_ROBOTS, Shelf

    out = []
    with Sim(Shelf()) as sim:
        p = sim._p
        box = sim._box_body([((0, 0, 1.0), (0.05, 0.05, 0.05))], (1, 0, 0, 1))
        col = p.createCollisionShape(p.GEOM_CYLINDER, radius=0.03, height=0.1)
        cyl = p.createMultiBody(baseMass=0.1, baseCollisionShapeIndex=col)
        arm = R.Panda(sim, 0, DEFAULT_ROBOTS[0])
        arm.reset()
        hand = np.array(sim.link_pose(arm.body, R.HAND_LINK)[0])
        # Bullet's contact breaking threshold is a process-wide global: put back to its 0.02 below.
        for threshold in ("default", 0.05):
            if threshold != "default":
                p.setPhysicsEngineParameter(contactBreakingThreshold=threshold)
            for gap in (-0.001, 0.0005, 0.003, 0.01, 0.03):
                p.resetBasePositionAndOrientation(cyl, [0.08 + gap, 0, 1.0], [0, 0, 0, 1])
                p.performCollisionDetection()
                rep = [round(c[8], 5) for c in p.getContactPoints(bodyA=cyl, bodyB=box)]
                close = [round(d, 5) for _, _, d in sim.closest(cyl, box, 0.05)]
                out.append(
                    f"threshold {threshold}: cylinder {gap * 1000:+.1f} mm from a box: contacts {rep}, closest {close}"
                )
            for gap in (0.0005, 0.003, 0.01):
                for z in np.linspace(0.3, -0.1, 4001):  # lower the cylinder onto the hand to this gap
                    p.resetBasePositionAndOrientation(cyl, list(hand + [0, 0, z]), [0, 0, 0, 1])
                    if min((d for _, _, d in sim.closest(cyl, arm.body, 0.1)), default=1.0) <= gap:
                        break
                p.performCollisionDetection()
                rep = [round(c[8], 5) for c in p.getContactPoints(bodyA=cyl, bodyB=arm.body)]
                close = min(d for _, _, d in sim.closest(cyl, arm.body, 0.05))
                out.append(
                    f"threshold {threshold}: cylinder {close * 1000:.2f} mm from the arm: contacts {rep} "
                    f"(the check fails below MARGIN = 4 mm only on a reported contact)"
                )
        p.setPhysicsEngineParameter(contactBreakingThreshold=0.02)
    return out


def lever(samples: int = 400, seed: int = 0) -> list[str]:
    """Largest distance of distal mesh vertices (+ the largest load) from each joint axis."""
    from dual_retrieval_env.arm import kinematics as K
    from dual_retrieval_env.motion import LEVER
    from dual_retrieval_env.motion import robots as R
    from dual_retrieval_env.sim.client import Sim

    scene, _ = sample_scene(12, seed)
    names = {0: "link1", 1: "link2", 2: "link3", 3: "link4", 4: "link5", 5: "link6", 6: "link7"}
    names |= {8: "hand", 9: "finger", 10: "finger"}
    verts = {link: K.mesh_vertices(n) for link, n in names.items()}
    r, h = 0.04, 0.25  # at least the largest sampled cylinder (r <= 0.0394, h <= 0.249)
    ring = [(r * np.cos(a), r * np.sin(a)) for a in np.linspace(0, 2 * np.pi, 24, endpoint=False)]
    load = np.array([[x, y, z] for x, y in ring for z in (-h / 2, h / 2)])
    worst = np.zeros(7)
    rng = np.random.default_rng(seed)
    with Sim(scene.shelf) as sim:
        arm = R.Panda(sim, 0, scene.robots[0])
        p = sim._p
        cyl = p.createMultiBody(
            baseMass=0.1, baseCollisionShapeIndex=p.createCollisionShape(p.GEOM_CYLINDER, radius=r, height=h)
        )
        frame = lambda body, link: sim.link_pose(body, link) if link is not None else sim.get_pose(body)
        for _ in range(samples):
            q = rng.uniform(arm.lower, arm.upper)
            arm.release()
            arm.set_fingers(0.04)
            arm.set_q(q)
            arm.attach(cyl, R.grasp_height(h) - h / 2)
            pts, depth = [], []
            for link, v in [*verts.items(), (None, load)]:
                o, quat = frame(cyl, None) if link is None else frame(arm.body, link)
                m = np.array(sim.matrix_from_quat(quat)).reshape(3, 3)
                pts.append(v @ m.T + o)
                depth += [6 if link is None else min(link, 6)] * len(v)
            pts, depth = np.concatenate(pts), np.array(depth)
            for j in range(7):
                o, quat = sim.link_pose(arm.body, j)
                axis = np.array(sim.matrix_from_quat(quat)).reshape(3, 3)[:, 2]
                v = pts[depth >= j] - o
                worst[j] = max(worst[j], np.linalg.norm(v - np.outer(v @ axis, axis), axis=1).max())
    return [
        f"{samples} random configurations, a {r} x {h} m load: largest lever arm per joint {np.round(worst, 3).tolist()}",
        f"LEVER {LEVER.tolist()}; ratio {np.round(worst / LEVER, 3).tolist()}",
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parts = ["verdicts", "ab", "kernel", "episodes", "contacts", "lever"]
    ap.add_argument("parts", nargs="*", default=["verdicts"], choices=parts)
    ap.add_argument("--n-objects", type=int, default=20)
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--seeds", type=int, default=1)
    args = ap.parse_args()
    if "verdicts" in args.parts:
        print(verdicts(args.n_objects, args.steps, args.seeds))
    if "ab" in args.parts:
        print(ab(args.n_objects, args.steps, args.seeds))
    if "kernel" in args.parts:
        print(kernel(args.n_objects, args.steps, args.seeds))
    if "episodes" in args.parts:
        print(episodes(args.n_objects, args.steps, args.seeds))
    if "contacts" in args.parts:
        print("\n".join(contacts()))
    if "lever" in args.parts:
        print("\n".join(lever()))


if __name__ == "__main__":
    main()
