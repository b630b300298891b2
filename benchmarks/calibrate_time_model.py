"""Calibrate the geometric-mode time model per action kind against planned motions.

Runs planned-mode episodes (``motion="planned"``) with the ``distance`` and
``random`` policies, records every executed task's four planned action durations
(pick, standby after pick, place, standby after place) next to the scene it was
planned on, fits :func:`dual_retrieval_env.mmas.time_model.task_features` -> duration per
kind by least squares on one half of the instances (an instance is one
(n_objects, seed) scene; both policies' episodes of it fall in the same half) and
reports on the other half: n, Pearson r, mean error (model - planned), mean
absolute error, mean planned and mean model duration. The fitted coefficients are
printed as a ``DEFAULT_COEFFICIENTS`` literal for ``time_model.py`` and saved as JSON.

The shelf-exit model (``time_model.EXIT_FEATURES``: when the carried object has left
the shelf, in seconds into the carry-out, which planned mode measures on the
trajectory) is fitted and reported the same way, with the share of held-out tasks it
releases early (before the planned exit), and printed as ``DEFAULT_EXIT_COEFFICIENTS``.

    python benchmarks/calibrate_time_model.py --episodes 40 --n-objects 12 20 --workers 2

``--data FILE`` caches the collected tasks (re-runs only fit); ``--ranking`` adds
the assignment-ranking check of :mod:`benchmarks.time_model_ranking`.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from multiprocessing import Pool
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # `python benchmarks/<script>.py` from anywhere; workers import benchmarks
    sys.path.insert(0, str(ROOT))

from dual_retrieval_env.arm.time_parameterisation import close_time, open_time  # noqa: E402
from dual_retrieval_env.mmas import time_model  # noqa: E402
from dual_retrieval_env.mmas.schedule import TASK_ACTIONS  # noqa: E402
from dual_retrieval_env.world.scene import Scene  # noqa: E402

POLICIES = ("distance", "random")
KIND_NAMES = time_model.KINDS  # pick, standby_pick, place, standby_place


# -- data --------------------------------------------------------------------------------
def record_episode(job: tuple[str, int, int]) -> list[dict]:
    """Every executed task of one planned-mode episode, with its planned durations.

    The scene each task was planned on is the ``info["scene"]`` before the step; the
    durations are the schedule's actions of that task; the place slot is the robot's
    count of earlier tasks (the motion layer's round robin); the approach point the
    motion layer actually used (it may fall back to a later one) is logged by
    wrapping the env's planner (diagnostic only).
    """
    import gymnasium as gym

    import dual_retrieval_env  # noqa: F401 - registers the env
    from baselines import make_policy
    from benchmarks.common import quiet_stdout

    policy_name, n_objects, seed = job
    with quiet_stdout():
        env = gym.make("DualRetrieval-v0", n_objects=n_objects, motion="planned")
        try:
            base = env.unwrapped
            obs, info = env.reset(seed=seed)
            planner = base._executor.planner
            used: list = []
            plan_task = planner.plan_task

            def logged(scene, robot, obj, **kw):
                out = plan_task(scene, robot, obj, **kw)
                if out.ok:
                    path = kw.get("approach_path")
                    used.append(None if path is None else np.asarray(path, dtype=float).tolist())
                return out

            planner.plan_task = logged
            executor, exits = base._executor, []
            plan = executor.plan

            def plan_logged(scene, robot, obj):
                out = plan(scene, robot, obj)
                if out.ok:
                    exits.append(out.shelf_exit)
                return out

            executor.plan = plan_logged
            policy = make_policy(policy_name)
            policy.reset(seed=seed)
            rows, slots, done = [], [0] * base.num_robots, False
            while not done:
                action = policy(obs, info)
                scene = info["scene"]
                obj, robot = base.decode(action)
                obs, _, terminated, truncated, info = env.step(action)
                done = terminated or truncated
                if info["motion_failed"] or info["invalid_action"]:
                    continue
                task = len(base.schedule.tasks) - 1
                durations = _task_durations(base.schedule, task)
                rows.append(
                    {
                        "policy": policy_name,
                        "n_objects": n_objects,
                        "seed": seed,
                        "scene": scene.to_dict(),
                        "obj": obj,
                        "robot": robot,
                        "slot": slots[robot],
                        "approach": used[-1] if used else None,
                        "durations": durations,
                        "shelf_exit": exits[-1],
                    }
                )
                slots[robot] += 1
            return rows
        finally:
            env.close()


def _task_durations(schedule, task: int) -> list[float]:
    """The four action durations of ``task`` in execution order (steps are in time order)."""
    acts = [a for s in schedule.steps for a in s.actions.values() if a.task == task]
    assert [a.kind for a in acts] == list(TASK_ACTIONS), [a.kind for a in acts]
    return [float(a.duration) for a in acts]


def collect(n_objects: list[int], episodes: int, seed: int, workers: int) -> list[dict]:
    """Tasks of ``episodes`` seeds per (policy, n_objects), in a deterministic order."""
    from tqdm import tqdm

    jobs = [(p, n, seed + k) for n in n_objects for k in range(episodes) for p in POLICIES]
    out: list[list[dict]] = []
    if workers > 1:
        with Pool(workers) as pool:
            out = list(tqdm(pool.imap(record_episode, jobs), total=len(jobs), desc="planned episodes"))
    else:
        out = [record_episode(j) for j in tqdm(jobs, desc="planned episodes")]
    return [r for rows in out for r in rows]


def features(rows: list[dict], names=None) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Per kind, the (n, F) matrix of :func:`time_model.task_features`; and the (n, 4) gripper times."""
    feats, grip = [], []
    for r in rows:
        scene = Scene.from_dict(r["scene"])
        feats.append(time_model.task_features(scene, r["robot"], r["obj"], r["slot"], names))
        rad = float(scene.radii[r["obj"]])
        grip.append((close_time(rad), 0.0, open_time(rad), 0.0))
    return {k: np.array([f[k] for f in feats]) for k in (names or time_model.FEATURES)}, np.array(grip)


def fit_model(rows: list[dict], train: np.ndarray, names=None) -> dict[str, dict[str, float]]:
    """Per kind, least-squares coefficients of the movement time (duration - gripper time)."""
    names = names or time_model.FEATURES
    X, grip = features(rows, names)
    Y = np.array([r["durations"] for r in rows]) - grip
    return {k: dict(zip(names[k], (float(v) for v in fit(X[k][train], Y[train, i])))) for i, k in enumerate(KIND_NAMES)}


def predict(model: time_model.TimeModel, rows: list[dict]) -> np.ndarray:
    """(n, 4) model durations of the recorded tasks at speed 1."""
    return np.array(
        [model.task_durations(Scene.from_dict(r["scene"]), r["robot"], r["obj"], r["slot"], 1.0) for r in rows]
    )


def exit_features(rows: list[dict]) -> np.ndarray:
    """(n, F) matrix of :data:`time_model.EXIT_FEATURES` of the recorded tasks."""
    names = {"exit": time_model.EXIT_FEATURES}
    return np.array(
        [
            time_model.task_features(Scene.from_dict(r["scene"]), r["robot"], r["obj"], r["slot"], names)["exit"]
            for r in rows
        ]
    )


def exit_report(rows: list[dict], train: np.ndarray) -> tuple[dict[str, float], str]:
    """The shelf-exit fit on the fitting half, reported on the held-out half, and its literal."""
    X, y = exit_features(rows), np.array([r["shelf_exit"] for r in rows], float)
    coef = dict(zip(time_model.EXIT_FEATURES, (float(v) for v in fit(X[train], y[train]))))
    carry = np.array([r["durations"][1] for r in rows])
    pred = np.clip(X @ np.array(list(coef.values())), 0.0, carry)  # the model, clamped to the planned carry-out
    held = report(pred[~train], y[~train])
    held["early"] = float(np.mean(pred[~train] < y[~train] - 1e-9))
    held["fraction"] = float(np.mean(y[~train] / carry[~train]))
    literal = "DEFAULT_EXIT_COEFFICIENTS = {" + ", ".join(f"{n!r}: {v:.4f}" for n, v in coef.items()) + "}"
    return held, literal


# -- fit ---------------------------------------------------------------------------------
def fit(X: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Least-squares coefficients of ``y ~ X`` (X already holds the constant column)."""
    coef, *_ = np.linalg.lstsq(np.asarray(X, float), np.asarray(y, float), rcond=None)
    return coef


def split(rows: list[dict], seed: int) -> np.ndarray:
    """Boolean mask of the fitting half; instances are (n_objects, seed) scenes."""
    keys = sorted({(r["n_objects"], r["seed"]) for r in rows})
    perm = np.random.default_rng(seed).permutation(len(keys))
    train_keys = {keys[i] for i in perm[: len(keys) // 2]}
    return np.array([(r["n_objects"], r["seed"]) in train_keys for r in rows])


def report(pred: np.ndarray, true: np.ndarray) -> dict[str, float]:
    """n, Pearson r, mean error, MAE, mean planned, mean model."""
    err = pred - true
    r = float(np.corrcoef(pred, true)[0, 1]) if len(true) > 2 and np.std(pred) > 0 else float("nan")
    return {
        "n": len(true),
        "r": r,
        "me": float(err.mean()),
        "mae": float(np.abs(err).mean()),
        "planned": float(true.mean()),
        "model": float(pred.mean()),
    }


def table(stats: dict[str, dict[str, float]], title: str) -> str:
    lines = [
        title,
        "| kind | n | r | mean err (s) | MAE (s) | mean planned (s) | mean model (s) |",
        "|---|---|---|---|---|---|---|",
    ]
    for k, s in stats.items():
        lines.append(
            f"| {k} | {s['n']} | {s['r']:.3f} | {s['me']:+.3f} | {s['mae']:.3f} | {s['planned']:.3f} | {s['model']:.3f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=40, help="seeds per (policy, n_objects)")
    parser.add_argument("--n-objects", type=int, nargs="+", default=[12, 20])
    parser.add_argument("--seed", type=int, default=0, help="first scene seed; also seeds the split")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--data", type=Path, default=None, help="cache of the collected tasks (JSON)")
    parser.add_argument("--out", type=Path, default=Path("results/time_model_coefficients.json"))
    parser.add_argument("--ranking", action="store_true", help="also run the assignment-ranking check")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    if args.data is not None and args.data.exists():
        rows = json.loads(args.data.read_text())
    else:
        rows = collect(args.n_objects, args.episodes, args.seed, args.workers)
        if args.data is not None:
            args.data.parent.mkdir(parents=True, exist_ok=True)
            args.data.write_text(json.dumps(rows))
    print(
        f"tasks: {len(rows)} from {len({(r['n_objects'], r['seed']) for r in rows})} instances "
        f"({time.perf_counter() - t0:.0f} s)"
    )
    Y = np.array([r["durations"] for r in rows])
    train = split(rows, args.seed)
    coefs = fit_model(rows, train)
    legacy = time_model.TimeModel(coefficients=None)
    P_new, P_old = predict(time_model.TimeModel(coefficients=coefs), rows), predict(legacy, rows)
    old = {k: report(P_old[~train, i], Y[~train, i]) for i, k in enumerate(KIND_NAMES)}
    fitted = {k: report(P_new[train, i], Y[train, i]) for i, k in enumerate(KIND_NAMES)}
    held = {k: report(P_new[~train, i], Y[~train, i]) for i, k in enumerate(KIND_NAMES)}
    print(table(old, f"\nold distance model (ee_speed {legacy.ee_speed} m/s), held-out half:"))
    print(table(fitted, "\nrefit, fitting half:"))
    print(table(held, "\nrefit, held-out half:"))
    exit_held, exit_literal = exit_report(rows, train)
    print(table({"shelf_exit": exit_held}, "\nshelf exit, refit, held-out half:"))
    print(
        f"held-out tasks released early: {100 * exit_held['early']:.1f} %; "
        f"planned exit at {100 * exit_held['fraction']:.1f} % of the carry-out on average"
    )
    print(exit_literal)
    print("\nDEFAULT_COEFFICIENTS = {")
    for k, c in coefs.items():
        print(f"    {k!r}: {{" + ", ".join(f"{n!r}: {v:.4f}" for n, v in c.items()) + "},")
    print("}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        json.dumps({"coefficients": coefs, "held_out": held, "fitting": fitted, "argv": sys.argv[1:]}, indent=2)
    )
    print(f"saved {args.out}")
    if args.ranking:
        from benchmarks import time_model_ranking

        time_model_ranking.main(["--seed", str(args.seed + 10_000), "--workers", str(args.workers)])


if __name__ == "__main__":
    main()
