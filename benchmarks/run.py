"""Benchmarks of dual-retrieval-env: planning speed against N, the floor, throughput, memory.

    python benchmarks/run.py            # full run (~15 min on 2 cores)
    python benchmarks/run.py --quick    # fewer N and episodes (< 2 min)

Prints Markdown tables and writes them, with a description of the machine, to
``benchmarks/RESULTS.md`` (a full run; ``--out`` to choose, ``--no-write`` to skip),
between its begin / end marker lines: the hand-written sections after them stay. Timings
are wall clock on a possibly shared machine: read them as orders of magnitude.
What is measured is described in ``benchmarks/planning.py`` (T-graph, Search,
motion, TAMP, floor), ``benchmarks/throughput.py`` (steps/s, episodes/s, RSS),
``benchmarks/backends.py`` (bench episodes/s: serial, process pool, Ray),
``benchmarks/profile_task.py`` (cProfile split of a planned task) and
``benchmarks/physics_speed.py`` (the real-time factor of ``motion="physics"`` at N = 20),
``benchmarks/bank_speed.py`` (one geometric env with and without scene banks),
``benchmarks/training_speed.py`` (``dual-retrieval train`` steps/s) and
``benchmarks/learning.py`` (the shipped learned allocator against the planners). The
last two need the ``rl`` extra and are skipped without it.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # `python benchmarks/run.py` from anywhere
    sys.path.insert(0, str(ROOT))

from benchmarks import (  # noqa: E402
    backends,
    bank_speed,
    learning,
    physics_speed,
    planning,
    profile_task,
    throughput,
    training_speed,
)
from benchmarks.common import SCALE_SHELF_WIDTH, machine, scale_shelf, table, without_scene_banks  # noqa: E402

RESULTS = ROOT / "benchmarks" / "RESULTS.md"
FULL_N = (8, 12, 16, 20, 30, 40)
QUICK_N = (8, 12, 20)
#: N of the scale rows, sampled in the wider shelf (``benchmarks.common.scale_shelf``).
SCALE_N = (40, 60)


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def parse(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer N values and episodes (< 2 min)")
    ap.add_argument("--n-objects", type=int, nargs="+", default=None, help=f"N values (default {FULL_N})")
    ap.add_argument(
        "--scale-n",
        type=int,
        nargs="*",
        default=None,
        help=f"N values sampled in the {SCALE_SHELF_WIDTH:.2f} m scale shelf (default {SCALE_N}; quick: none)",
    )
    ap.add_argument("--scenes", type=int, default=None, help="scenes per N for T-graph and Search (10; quick 3)")
    ap.add_argument("--episodes", type=int, default=None, help="planned episodes per N (3; quick 1)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--out",
        type=Path,
        default=None,
        help="Markdown output (default benchmarks/RESULTS.md for a full run; --quick writes only with --out)",
    )
    ap.add_argument("--no-write", action="store_true", help="print only")
    ap.add_argument(
        "--skip",
        nargs="*",
        default=[],
        choices=["planning", "profile", "throughput", "backends", "memory", "physics", "bank", "training", "learning"],
    )
    return ap.parse_args(argv)


def learning_sections(args: argparse.Namespace, emit) -> None:
    """The training-throughput and learned-allocator sections (skipped without the rl extra)."""
    rl = importlib.util.find_spec("sb3_contrib") is not None
    if not rl:
        log("training and learning: skipped (no rl extra)")
    if "training" not in args.skip and rl:
        log("training throughput ...")
        rows = training_speed.measure(20.0 if args.quick else 60.0, 1, log=log)
        emit(
            "Training throughput",
            "`dual-retrieval train` in geometric mode at N = 12 (`benchmarks/training_speed.py`): env steps per "
            "second of `learn`, the PPO updates included, one run per row. Side by side against an older commit: "
            "`python -m benchmarks.training_speed --baseline COMMIT`.",
            training_speed.speed_table(rows),
        )

    if "learning" not in args.skip and rl:
        log("learned allocator ...")
        record = learning.shipped_record()
        report = learning.evaluate(3 if args.quick else 20, learning.LEARNING_N, "geometric", args.seed)
        emit(
            "The shipped learned allocator",
            '`agents/models/ppo_set.zip` (`make_policy("ppo")`) as its record (`ppo_set.json`) says it was '
            "trained; then paired against the planners on the same instances per N (`benchmarks/learning.py`: "
            "`python -m agents.benchmark --motion geometric`, DualRetrieval-v1; N = 24 is outside its curriculum). "
            "The planned-motion evaluation is in docs/learning.md.",
            learning.record_table(record),
        )
        emit(
            "Learned allocator: outcomes",
            "Success, invalid actions, mean makespan over the solved episodes.",
            learning.outcome_table(report),
        )
        emit(
            "Learned allocator: paired against each planner",
            "Reduction = 1 - mean(ppo) / mean(other), paired "
            "over the instances both solved; 95 % bootstrap CI; two-sided sign test.",
            learning.paired_table(report),
        )


def main(argv=None) -> int:
    args = parse(argv)
    without_scene_banks()  # resets sample, as the figures say
    ns = args.n_objects or (QUICK_N if args.quick else FULL_N)
    scale_ns = args.scale_n if args.scale_n is not None else (() if args.quick else SCALE_N)
    n_scenes = args.scenes or (3 if args.quick else 10)
    n_eps = args.episodes or (1 if args.quick else 3)
    t_start = time.perf_counter()
    info = machine()
    sections = [
        "# Benchmark results\n",
        f"`python benchmarks/run.py{' --quick' if args.quick else ''}` on {info['date']}.\n",
        f"- Machine: {info['nproc']} cores ({info['cpu']}), {info['platform']}, shared and noisy",
        f"- Python {info['python']}; {info['packages']}",
        f"- N = {', '.join(map(str, ns))}"
        + (f", and {', '.join(map(str, scale_ns))} in a {SCALE_SHELF_WIDTH:.2f} m shelf" if scale_ns else "")
        + f"; {n_scenes} scenes per N for T-graph and Search; "
        f"{n_eps} planned-mode Search episode(s) per N (seed {args.seed})\n",
    ]

    if "planning" not in args.skip:
        log("planning speed ...")
        results = [planning.bench_n(n, n_scenes, n_eps, args.seed, log=log) for n in ns]
        results += [planning.bench_n(n, n_scenes, n_eps, args.seed, log=log, shelf=scale_shelf()) for n in scale_ns]
        sections += [
            "## Planning speed against N\n",
            "T-graph build: cold build (no cache), mean over scenes. Search: "
            "`search_allocation` on the initial scene with an empty T-graph cache. Motion: every "
            "`MotionPlanner.plan_task` call of the planned episodes (failed pairs included; RRT calls = "
            'calls that needed RRTConnect). TAMP / task: `info["metrics"]["planning_time_per_task"]` '
            "of a Search episode in planned mode (motion planning + T-graph replanning; the policy's "
            "own compute is the next column). Paper: Table II, Search. Rows marked with a shelf width "
            f"were sampled in a {SCALE_SHELF_WIDTH:.2f} m wide shelf (twice the default width; default depth, "
            "height and arm layout): the default shelf cannot hold N = 60, and N = 40 in it is close to "
            "the densest packing the sampler reaches.\n",
            table(*planning.speed_table(results)),
            *(["", *planning.notes(results)] if planning.notes(results) else []),
            "\n## The floor: pybullet queries and their unit cost\n",
            "Counts are the `Sim.counters` deltas inside `plan_task` (the last column: whole episodes, "
            "arm-against-arm conflict checks of the sequencer included). Unit costs are one "
            "`Sim.inverse_kinematics` call and one `Sim.contacts_fast` query timed alone in a tight loop on "
            "the same Sim. Floor = IK calls x IK unit + collision queries x collision unit; "
            "overhead = motion time / floor (what the posing, Python and OMPL around the queries cost). Collision unit: configurations of the episodes' planned trajectories, so a unit varies with N and the scene.\n",
            table(*planning.floor_table(results)),
            "",
        ]
        print("\n".join(sections[sections.index("## Planning speed against N\n") :]), flush=True)

    if "profile" not in args.skip:
        log("profile ...")
        shares, total, motions, _ = profile_task.profile(12, args.seed, tasks=1)
        tm = motions[0]
        sec = [
            "## Where a planned task's time goes (cProfile)\n",
            f"First task of a Search episode, N = 12, seed {args.seed}: object {tm.obj} by robot {tm.robot}, "
            f"ok={tm.ok}, RRT={tm.used_rrt}, {tm.ik_calls} IK calls, {tm.collision_checks} collision queries. "
            "Own time per part; pybullet C time is the own time of the thin `sim/client.py` wrapper calling it "
            "(cProfile cannot see calls through `BulletClient`).\n",
            table(*profile_task.profile_table(shares, total)),
        ]
        shares_ep, total_ep, motions_ep, _ = profile_task.profile(12, args.seed, tasks=1000)
        rrt = sum(m.used_rrt for m in motions_ep)
        sec += [
            f"\nAll {len(motions_ep)} `plan_task` calls of the same episode ({rrt} with RRT):\n",
            table(*profile_task.profile_table(shares_ep, total_ep)),
            "",
        ]
        sections += sec
        print("\n".join(sec), flush=True)

    def emit(title: str, intro: str, rows_table: tuple) -> None:
        sec = [f"## {title}\n", intro + "\n", table(*rows_table), ""]
        sections.extend(sec)
        print("\n".join(sec), flush=True)

    if "throughput" not in args.skip:
        log("throughput ...")
        rows = throughput.throughput(args.quick, log=log)
        emit(
            "Env throughput",
            "Random masked actions, whole episodes, resets included, N = 12 (`benchmarks/throughput.py`). "
            "2 independent processes: two single envs at once, steps summed (the most two cores give, no "
            'lockstep). Vector: `gym.make_vec(..., num_envs=2, vectorization_mode="async")`, masks from '
            '`infos["action_mask"]` (one pipe round trip per step) or `envs.call("action_masks")` (two, as '
            "MaskablePPO). Batched: `BatchedVectorEnv` (`dual_retrieval_env/vector/vector_env.py`), 2 workers holding K envs "
            'each (`gym.make_vec(..., num_envs=2 * K, vectorization_mode="vector_entry_point", workers=2)`), masks '
            "from infos or its `action_masks()`. Steps summed over envs (autoreset steps not counted). The tgraph rows alternate "
            "and are summed over repetitions; x 1 env: steps/s over the 1-env row of the same mode.",
            throughput.throughput_table(rows),
        )
        if note := throughput.ceiling_note(rows):
            sections.insert(len(sections) - 1, note + "\n")
            print(note, flush=True)

    if "backends" not in args.skip:
        log("bench backends ...")
        rows = backends.throughput(episodes=8, workers=2, log=log)
        emit(
            "Bench throughput by backend",
            "`dual-retrieval bench` jobs (`baselines.bench.runner.run_bench`): `search` on 8 instances at N = 12, "
            "tgraph and planned mode, on 2 cores; rows checked equal to the serial ones. Wall time includes each "
            "backend's start-up (pool processes and their imports, `ray.init` of a local instance), which dominates "
            "in geometric mode, where an episode takes tens of milliseconds.",
            backends.throughput_table(rows),
        )

    if "memory" not in args.skip:
        log("memory ...")
        rows = throughput.memory(args.quick, log=log)
        emit(
            "Memory (resident set size)",
            "`VmRSS` from /proc/self/status in a fresh process, N = 12, `env.reset(seed=i)` repeatedly. "
            "The T-graph caches (sweeps, graphs, robot views and plans, each a bounded LRU in `memo.scene_cache`) "
            "hold up to 4,096 states each, so geometric-mode RSS grows until they are full (the largest fill at about "
            "1,000-2,000 resets at N = 12) and then levels off; the target is at most 150 MiB after 1,000.",
            throughput.memory_table(rows),
        )

    if "physics" not in args.skip:
        log("physics ...")
        rows = [physics_speed.measure(20, args.seed + k) for k in range(1 if args.quick else 3)]
        emit(
            'Physics mode: real-time factor at N = 20 (`motion="physics"`)',
            "Distance-policy episodes at N = 20 (`benchmarks/physics_speed.py`). RTF = simulated seconds of the "
            "executed MMAS steps (240 Hz `stepSimulation`) per wall second spent stepping them (objects' "
            "settling and the reading back included; planning excluded). Target: at least 5 on 2 cores.",
            physics_speed.rtf_table(rows),
        )

    if "bank" not in args.skip:
        log("scene banks ...")
        rows = bank_speed.measure([12, 20], 50 if args.quick else 600, 1 if args.quick else 3, 2, log=log)
        emit(
            "Scene banks: one geometric env with and without a bank",
            "Random masked actions, each episode reset with a new seed (`benchmarks/bank_speed.py`): a bank of "
            "the seeds built in a temporary directory, and one keeping the scenes' T-graph tables "
            "(`dual-retrieval bank build --tables`), against sampling every scene; the episodes are checked equal. "
            "Reset and step are mean CPU ms; lookup is the bank's part of a reset alone; file is the bank's size.",
            bank_speed.speed_table(rows),
        )

    learning_sections(args, emit)

    sections.append(f"Total benchmark wall time: {time.perf_counter() - t_start:.0f} s.\n")
    out = args.out or (None if args.quick else RESULTS)
    if out is not None and not args.no_write:
        write_generated(out, "\n".join(sections))
        log(f"written to {out}")
    return 0


#: The lines around what a run writes into an existing results file: the hand-written
#: sections after them (measurements of single changes, with their commands) stay.
BEGIN = "<!-- benchmarks/run.py: begin (generated; a full run replaces up to the end marker) -->"
END = "<!-- benchmarks/run.py: end -->"


def write_generated(path: Path, text: str) -> None:
    """Write ``text`` between the :data:`BEGIN` and :data:`END` lines of ``path``.

    A new file gets the markers. An existing file keeps everything outside them; one
    without both markers is not overwritten (``ValueError``: choose ``--out``).
    """
    block = f"{BEGIN}\n{text.rstrip()}\n{END}\n"
    if not path.exists():
        path.write_text(block)
        return
    old = path.read_text()
    start, end = old.find(BEGIN), old.find(END)
    if start < 0 or end < start:
        raise ValueError(f"{path} has no {BEGIN!r} ... {END!r} block to replace; pass --out")
    rest = old[end + len(END) :].lstrip("\n")
    path.write_text(old[:start] + block + ("\n" + rest if rest else ""))


if __name__ == "__main__":
    sys.exit(main())
