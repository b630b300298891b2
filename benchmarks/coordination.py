"""What each coordination rule of the asynchronous timeline is worth, one added at a time.

Plays one policy (Search by default) on the instances of ``dual-retrieval bench
--seed S --n-objects N --episodes K`` in the synchronised schedule and in the
asynchronous one with its coordination built up rule by rule:

* ``delays alone``: every action at its first clear start (``Timeline(yields=())``), the
  next pick after the previous carry-out;
* ``+ return yields``: the other arm's return waits at its slot (``yields=("return",)``);
* ``+ place yields``: or its place and return wait at standby (``yields=YIELDS``);
* ``+ shelf exit``: the next pick once the previous object has left the shelf, part-way
  through its carry-out: ``DualRetrieval-v1`` as it is;
* ``no conflicts``: the same without any conflict check (the bound the rules approach).

Each row is paired against the synchronised episodes of the same instances (reduction
of the mean makespan, 95 % bootstrap CI, wins/ties/losses, sign test).

    python benchmarks/coordination.py --episodes 30 --n-objects 20 --seed 2026 --motion geometric
    python benchmarks/coordination.py --episodes 12 --n-objects 20 --seed 2026 --motion planned --workers 2
"""

from __future__ import annotations

import argparse
import functools
import sys
from multiprocessing import Pool
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # `python benchmarks/<script>.py` from anywhere; workers import benchmarks
    sys.path.insert(0, str(ROOT))

from baselines.bench.paired import paired_comparison  # noqa: E402
from benchmarks.common import table  # noqa: E402
from dual_retrieval_env.mmas.timeline import YIELDS  # noqa: E402

#: (name, yields, shelf exit used, conflicts checked); None: the synchronised steps.
VARIANTS: tuple[tuple[str, tuple[str, ...] | None, bool, bool], ...] = (
    ("sync", None, False, True),
    ("delays alone", (), False, True),
    ("+ return yields", ("return",), False, True),
    ("+ place yields", YIELDS, False, True),
    ("+ shelf exit (v1)", YIELDS, True, True),
    ("no conflicts", YIELDS, True, False),
)


def play(job: dict[str, Any]) -> dict[str, Any]:
    """One episode of ``job``'s policy on its instance under its variant."""
    import gymnasium as gym

    import dual_retrieval_env  # noqa: F401 - registers the env ids
    from baselines.policies.registry import resolve_policy
    from benchmarks.common import quiet_stdout
    from dual_retrieval_env import env as env_module
    from dual_retrieval_env.episode import play_episode
    from dual_retrieval_env.mmas.timeline import Timeline

    name, yields, use_exit, checked = next(v for v in VARIANTS if v[0] == job["variant"])
    with quiet_stdout():
        if yields is None:
            env = gym.make("DualRetrieval-v0", n_objects=job["n_objects"], motion=job["motion"])
        else:
            # The env builds its timeline at reset; give it this variant's rules.
            env_module.Timeline = lambda n, conflict: Timeline(n, conflict if checked else None, yields=yields)
            env = gym.make("DualRetrieval-v1", n_objects=job["n_objects"], motion=job["motion"])
        try:
            env.reset(seed=0)  # builds the executor, whose plan is wrapped below
            ex = env.unwrapped._executor
            if not use_exit:
                plan = type(ex).plan.__get__(ex)
                ex.plan = lambda scene, robot, obj: _without_exit(plan(scene, robot, obj))
            log = play_episode(env, resolve_policy(job["policy"]), job["seed"], {"scene": job["scene"]})
        finally:
            env_module.Timeline = Timeline
            env.close()
    return {
        "policy": name,
        "n_objects": job["n_objects"],
        "episode": job["episode"],
        "success": log.metrics["success"],
        "makespan": log.metrics["makespan"],
    }


def _without_exit(outcome):
    """The plan with no shelf exit: the object counts as in the shelf until the carry-out ends."""
    from dataclasses import replace

    return replace(outcome, shelf_exit=None)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--n-objects", type=int, default=20)
    parser.add_argument("--seed", type=int, default=2026, help="bench seed of the instances")
    parser.add_argument("--policy", default="search")
    parser.add_argument("--motion", default="geometric", choices=("geometric", "planned"))
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args(argv)
    from tqdm import tqdm

    from baselines.bench.instances import sample_instances

    instances = sample_instances([args.n_objects], args.episodes, args.seed)
    jobs = [
        {"variant": v[0], "policy": args.policy, "motion": args.motion, "n_objects": i.n_objects}
        | {"episode": i.episode, "seed": i.seed, "scene": i.scene}
        for v in VARIANTS
        for i in instances
    ]
    run = functools.partial(tqdm, total=len(jobs), desc="episodes")
    if args.workers > 1:
        with Pool(args.workers) as pool:
            rows = list(run(pool.imap(play, jobs)))
    else:
        rows = [play(j) for j in run(jobs)]
    out = []
    for name, *_ in VARIANTS[1:]:
        c = next(c for c in paired_comparison(rows, reference=name) if c["other"] == "sync")
        out.append(
            [
                name,
                c["pairs"],
                c["reference_mean"],
                c["other_mean"],
                c["reduction_pct"],
                f"[{c['ci_low_pct']:.1f}, {c['ci_high_pct']:.1f}]",
                f"{c['wins']}/{c['ties']}/{c['losses']}",
                c["sign_p"],
            ]
        )
    print(
        f"\n{args.policy}, {len(instances)} instances of N = {args.n_objects} (bench seed {args.seed}), "
        f"motion {args.motion}: each rule added, against sync\n"
    )
    header = ["variant", "pairs", "async (s)", "sync (s)", "reduction (%)", "95 % CI (%)", "w/t/l", "sign p"]
    print(table(header, out))


if __name__ == "__main__":
    main()
