"""Separation certificates against the plain contact check, on real planned episodes.

Four measurements (each prints one line):

1. ``verdicts``: every segment the planner checks in fine (``first_hit`` after a
   passing coarse pass, at least ``MIN_CERTIFIED`` samples) is given to the planner's
   :class:`~dual_retrieval_env.motion.separation.Separation` and every sample is
   checked plainly as well: certified samples, false certificates (certified but
   rejected by the plain check: must be 0) and the certifier's time per sample.
2. ``ab``: each such fine pass run twice, with and without certificates, in
   alternating order, on the spot: the same verdicts, the contact queries and the
   seconds of each.
3. ``kernel``: the compiled surplus against the numpy one on the same fine passes: the
   largest difference, the cost per sample of each, and the first call's time
   (numba's compilation on a fresh checkout, its load from the disk cache after).
4. ``episodes``: whole planned episodes with and without certificates (see
   :func:`episodes`).

    python -m benchmarks.separation_probe verdicts ab kernel episodes --n-objects 20 --steps 4 --seeds 2
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import dual_retrieval_env  # noqa: F401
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
        ok = sep.clear(arm, pts, check._excluded(), check._carry_free)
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
    """The compiled surplus against the numpy one on the fine passes: agreement and cost."""
    stats = {"n": 0, "calls": 0, "diff": 0.0, "numpy": 0.0, "compiled": 0.0}

    def visit(check, pts):
        arm, sep = check.arm, check._separation
        excluded, free = check._excluded(), check._carry_free
        t = time.perf_counter()
        reference = sep.surplus_numpy(arm, pts, excluded, free)
        stats["numpy"] += time.perf_counter() - t
        t = time.perf_counter()
        compiled = sep._surplus_compiled(arm, pts, excluded, free)
        stats["compiled"] += time.perf_counter() - t
        stats["diff"] = max(stats["diff"], float(np.abs(compiled - reference).max()))
        stats["n"] += len(pts)
        stats["calls"] += 1

    _record(n_objects, steps, seeds, visit)
    n = max(stats["n"], 1)
    return (
        f"N = {n_objects}: {stats['calls']} fine passes, {n} samples: max |compiled - numpy| {stats['diff']:.1e}; "
        f"us per sample numpy {1e6 * stats['numpy'] / n:.1f}, compiled {1e6 * stats['compiled'] / n:.1f}; "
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
sep._surplus_compiled(arm, np.tile(arm.standby_q, (4, 1)), frozenset(), None)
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("parts", nargs="*", default=["verdicts"], choices=["verdicts", "ab", "kernel", "episodes"])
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


if __name__ == "__main__":
    main()
