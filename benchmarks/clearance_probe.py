"""Clearance-certified samples (session 7): what the contact query reports, LEVER, and the A/B speed.

Three measurements behind ``dual_retrieval_env/motion/clearance.py`` (its figures in
``benchmarks/RESULTS.md`` come from here):

1. ``contacts``: what ``performCollisionDetection`` + ``getContactPoints`` report for a
   cylinder planted at known gaps from a box body and from the arm's hand, at the
   default contact breaking threshold and a raised one, against ``getClosestPoints``.
2. ``lever``: the largest distance of any collision-mesh vertex of the arm, or of the
   largest carried cylinder, from each joint axis it moves with, over random
   configurations, against ``LEVER``.
3. ``ab``: the straight segments checked while planning the first tasks of a sampled
   scene, replayed with the plain coarse-to-fine check and with certificates,
   alternately: contact queries, distance evaluations, seconds, same verdicts.

    python -m benchmarks.clearance_probe --n-objects 20 --tasks 10 --reps 3
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from benchmarks.common import sample_scene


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
                close = [round(d, 5) for _, _, d in sim.pair_distances(cyl, box, 0.05)]
                out.append(
                    f"threshold {threshold}: cylinder {gap * 1000:+.1f} mm from a box: contacts {rep}, closest {close}"
                )
            for gap in (0.0005, 0.003, 0.01):
                for z in np.linspace(0.3, -0.1, 4001):  # lower the cylinder onto the hand to this gap
                    p.resetBasePositionAndOrientation(cyl, list(hand + [0, 0, z]), [0, 0, 0, 1])
                    if min((d for _, _, d in sim.pair_distances(cyl, arm.body, 0.1)), default=1.0) <= gap:
                        break
                p.performCollisionDetection()
                rep = [round(c[8], 5) for c in p.getContactPoints(bodyA=cyl, bodyB=arm.body)]
                close = min(d for _, _, d in sim.pair_distances(cyl, arm.body, 0.05))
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


def ab(n_objects: int = 20, seed: int = 0, tasks: int = 10, reps: int = 3, reach: float | None = None) -> list[str]:
    """Replay the unloaded straight segments of the first ``tasks`` plans: plain against certified.

    ``reach``: the certificates' ``REACH`` (m) for this run (None: the module's).
    """
    from dual_retrieval_env.motion import MotionPlanner, clearance
    from dual_retrieval_env.motion import robots as R
    from dual_retrieval_env.motion import segments as S
    from dual_retrieval_env.sim.client import Sim

    scene, reason = sample_scene(n_objects, seed)
    if scene is None:
        raise ValueError(reason)
    if reach is not None:
        clearance.REACH = reach
    sim = Sim(scene.shelf)
    arms = R.make_robots(sim, scene)
    planner = MotionPlanner(sim, arms, certify=True)
    planner.reset(scene)
    recorded: list[tuple[int, object, np.ndarray]] = []
    original = S.Segments._straight

    def spy(self, check, q0, q1, lazy=True):
        if check.arm.attached is None:
            recorded.append((len(done), check, self.densify(q0, q1)))
        return original(self, check, q0, q1, lazy)

    done: list = []
    S.Segments._straight = spy
    try:
        for obj in sorted(scene.present):
            for robot in range(scene.num_robots):  # the first robot that plans it
                if len(done) < tasks and not (done and done[-1].obj == obj and done[-1].ok):
                    done.append(planner.plan_task(scene, obj, robot))
    finally:
        S.Segments._straight = original

    def replay(fn) -> tuple[float, list[bool]]:
        seconds, verdicts, task = 0.0, [], -1
        for k, check, pts in recorded:
            if k != task:  # the world as that task saw it (slots of earlier tasks aside)
                planner._prepare(scene)
                task = k
            t0 = time.perf_counter()
            verdicts.append(fn(check, pts)[0] is None)
            seconds += time.perf_counter() - t0
        return seconds, verdicts

    plain_s, cert_s, counts = [], [], {}
    for _ in range(reps):
        c0 = dict(sim.counters)
        t, plain = replay(S.first_hit)
        plain_s.append(t)
        c1 = dict(sim.counters)
        t, cert = replay(S.certified_hit)
        cert_s.append(t)
        c2 = dict(sim.counters)
        counts = {
            "plain queries": c1["collision"] - c0["collision"],
            "certified queries": c2["collision"] - c1["collision"],
            "distance evaluations": c2["clearance"] - c1["clearance"],
        }
        assert plain == cert, "certified verdicts differ"
    sim.close()
    a, b = min(plain_s), min(cert_s)
    return [
        f"N = {n_objects}, seed {seed}, REACH {clearance.REACH} m: {len(done)} plan_task calls, {len(recorded)} unloaded straight segments "
        f"({sum(plain)} valid), {reps} alternating replays, same verdicts",
        f"contact queries: plain {counts['plain queries']:,}; certified {counts['certified queries']:,} "
        f"+ {counts['distance evaluations']:,} distance evaluations",
        f"seconds (min over replays): plain {a:.3f}, certified {b:.3f}: certified speed {a / b:.2f}x the plain check's",
        f"per sample: plain {a / counts['plain queries'] * 1e6:.0f} us; per distance evaluation "
        f"{(b - a * counts['certified queries'] / counts['plain queries']) / counts['distance evaluations'] * 1e6:.0f} us",
    ]


def main() -> None:
    """Print the three measurements (or those named)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("parts", nargs="*", default=["contacts", "lever", "ab"], choices=["contacts", "lever", "ab"])
    ap.add_argument("--n-objects", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tasks", type=int, default=10)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--reach", type=float, default=None, help="ab: the certificates' REACH (m)")
    args = ap.parse_args()
    if "contacts" in args.parts:
        print("\n".join(contacts()))
    if "lever" in args.parts:
        print("\n".join(lever()))
    if "ab" in args.parts:
        print("\n".join(ab(args.n_objects, args.seed, args.tasks, args.reps, args.reach)))


if __name__ == "__main__":
    main()
