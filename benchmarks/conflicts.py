"""Where the arm-against-arm conflicts come from, and geometric mode's window rule against planned verdicts.

Plays planned-mode episodes (``motion="planned"``) of each policy on the same
instances under both schedules, the synchronised one (``schedule="sync"``) and the
asynchronous one (``schedule="async"``), with a recorder wrapped around the executor's
conflict predicate (``conflict`` for the steps, ``conflict_at`` for the timeline); the
env itself is not changed. It prints:

* the makespans per policy: sync, async, async without conflicts (the same tasks on the
  timeline with ``conflict=None``: async minus ``conflict_delay``), with the conflict
  delay, the idle fraction and the gap to ``makespan_lower_bound``, and the paired
  reductions (async against sync, Search against the others);
* every conflict check the schedules made, by the pair of action roles (pick,
  carry-out, place, return, and a robot's hold between two of its actions: at the
  grasp after its pick, at standby before its place, at its slot before its return):
  how often checked, how often colliding, at which offsets (``start_b - start_a``);
* where the asynchronous delays come from: per action, its start minus its ready time
  (when its robot, its task and the shelf let it start: the start it would have had
  without conflicts), cut at the candidate starts the timeline rejected and each piece
  charged to the interval that blocked it (a candidate at which the action itself was
  clear but a later interval of its task was not, the hold after the pick for
  instance, is charged to that interval's pair);
* the time-window rule of geometric mode (``time_model.actions_conflict_at``) against
  the planned verdicts like for like: for every pair of actions the timeline checked,
  the planned predicate is also called at every offset of a 0.1 s grid over their
  overlap (a hold, which has no length of its own, as a 0.1 s probe at every time of
  the other action; the holds either arm would take after the two actions are probed
  too, though this timeline may not have needed them), and the rule is asked about the
  same pair at the same offset with the actions' geometric-mode payloads (the T-graph
  entry point of the task, its place slot). Precision and recall are printed on the
  calibration instances (``--calibration-seed``) and on held-out ones (``--seed``), on
  the timeline's own checks and on the sweeps, for the rule in the code, for the
  whole-overlap rule it replaced and for windows refitted here on the calibration
  sweeps (printed as the ``CONFLICT_WINDOWS`` literal of ``time_model.py``).

    python benchmarks/conflicts.py --episodes 12 --n-objects 20 --seed 202 --calibration-seed 101 \\
        --workers 2 --data results/conflicts

``--data DIR`` keeps one JSON file per episode: a re-run only analyses, and an
interrupted one goes on where it stopped. ``--no-sync`` and ``--no-sweep`` skip the
synchronised episodes and the offset sweeps, ``--sweep-roles pick/carry_out ...``
sweeps only those pairs of roles (the sweeps are most of the time); ``--calibration-seed``
is optional.
``--motion geometric`` plays the same episodes in geometric mode (the rule's own checks
and delays; nothing to sweep). A planned episode takes seconds, its sweeps up to a
minute more; the command above takes about 25 minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter, defaultdict
from collections.abc import Callable, Sequence
from multiprocessing import Pool
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # `python benchmarks/<script>.py` from anywhere; workers import benchmarks
    sys.path.insert(0, str(ROOT))

from benchmarks.common import table  # noqa: E402
from dual_retrieval_env.mmas import time_model  # noqa: E402
from dual_retrieval_env.mmas.schedule import Action, Hold, hold_action  # noqa: E402
from dual_retrieval_env.world.scene import Scene  # noqa: E402

POLICIES = ("search", "random", "distance")
#: Grid step (s) of the offset sweeps: the timeline's candidate spacing.
SWEEP_STEP = 0.1


# -- roles -------------------------------------------------------------------------------
def trajectory_role(tr: Any) -> str:
    """The role of a planned trajectory: its primitive, the standbys told apart by what they carry."""
    if tr.action == "standby":
        return "carry_out" if tr.carry is not None else "return"
    return tr.action


def role(action: Action) -> str:
    """The role (:data:`time_model.ROLES`) of a sequencer action of either mode.

    A planned action's payload is its trajectory (a hold's: the trajectories around it);
    a geometric one's is what ``time_model.task_motions`` gives, read by
    ``time_model.action_role``.
    """
    m = action.motion
    before = m.before if isinstance(m, Hold) else m
    if not hasattr(before, "carry"):  # geometric mode
        return time_model.action_role(action) or action.kind
    if isinstance(m, Hold):
        return time_model.HOLD_ROLES[trajectory_role(before)]
    return trajectory_role(m)


# -- one episode -------------------------------------------------------------------------
class Recorder:
    """Wraps an executor's conflict predicate: logs every call, and sweeps each new pair's offsets.

    Attributes:
        calls: Per call, (a, start_a, b, start_b, verdict), the actions themselves.
        sweeps: Per pair of actions met (either order once), its offset sweep.
    """

    def __init__(
        self, predicate: Callable[..., bool], timed: bool, sweep: bool, roles: Sequence[str] | None = None
    ) -> None:
        self.predicate, self.timed, self.sweep = predicate, timed, sweep
        # Only pairs of these roles are swept ("pick/carry_out"); None: every pair.
        self.roles = None if roles is None else {frozenset(r.split("/")) for r in roles}
        self.calls: list[tuple[Action, float, Action, float, bool]] = []
        self.sweeps: list[dict[str, Any]] = []
        self.next_motion: dict[int, Any] = {}  # id(trajectory) -> the next one of its task
        self._seen: set[frozenset] = set()

    def __call__(self, a: Action, *args: Any) -> bool:
        if self.timed:
            start_a, b, start_b = args
            verdict = bool(self.predicate(a, start_a, b, start_b))
        else:
            (b,), start_a, start_b = args, 0.0, 0.0
            verdict = bool(self.predicate(a, b))
        self.calls.append((a, start_a, b, start_b, verdict))
        if self.sweep:
            self._sweep_once(a, b)
            # The holds either arm may take after the action checked, against the other's
            # action, though this schedule may not have met them: a delay elsewhere would.
            for x, y in ((a, b), (b, a)):
                if x.kind != "wait" and y.kind != "wait" and id(x.motion) in self.next_motion:
                    after = Action(x.robot, "standby", x.obj, 0.0, x.task, self.next_motion[id(x.motion)])
                    self._sweep_once(hold_action(x, after, SWEEP_STEP), y)
        return verdict

    def _sweep_once(self, a: Action, b: Action) -> None:
        if self.roles is not None and frozenset((role(a), role(b))) not in self.roles:
            return
        key = frozenset((_identity(a), _identity(b)))
        if key not in self._seen:
            self._seen.add(key)
            self.sweeps.append(self._sweep(a, b))

    def _sweep(self, a: Action, b: Action) -> dict[str, Any]:
        """The planned verdicts of pair (a, b) over a grid of offsets (a hold as a short probe)."""
        probe = a.kind == "wait" or b.kind == "wait"
        points = []
        if probe:  # the hold at every time of the other action, SWEEP_STEP long
            hold, other = (a, b) if a.kind == "wait" else (b, a)
            hold = Action(hold.robot, "wait", hold.obj, SWEEP_STEP, hold.task, hold.motion)
            for t in np.arange(0.0, other.duration, SWEEP_STEP):
                points.append((float(t), bool(self.predicate(hold, float(t), other, 0.0))))
            a, b = hold, other
        else:  # offset = start_b - start_a, wherever the two overlap
            for k in range(int(np.floor(-b.duration / SWEEP_STEP)) + 1, int(np.ceil(a.duration / SWEEP_STEP))):
                d = k * SWEEP_STEP
                points.append((d, bool(self.predicate(a, 0.0, b, d))))
        return {"a": _describe(a), "b": _describe(b), "probe": probe, "points": points}


def _identity(action: Action) -> tuple:
    """What identifies an action across checks (a hold is re-made per check: its two neighbours)."""
    m = action.motion
    return ("wait", id(m.before), id(m.after)) if isinstance(m, Hold) else ("move", id(m))


def _describe(action: Action) -> dict[str, Any]:
    return {"role": role(action), "task": action.task, "robot": action.robot, "duration": action.duration}


def attribute_delays(timeline: Any, calls: Sequence[tuple]) -> list[tuple[str, int, str, float]]:
    """Per placed action, its delay (start - ready) cut at the rejected candidates and charged
    to the intervals that blocked it (module docs): (role, task, blocker's role, seconds)."""
    placed = timeline.timeline
    by_robot: dict[int, list] = defaultdict(list)
    for p in placed:
        by_robot[p.robot].append(p)
    carry_out_end = {p.task: p.end for p in placed if p.kind == "standby" and role(p.action) == "carry_out"}
    index: dict[int, list[int]] = defaultdict(list)  # id(action) -> its calls
    for i, (a, *_rest) in enumerate(calls):
        index[id(a)].append(i)
    out: list[tuple[str, int, str, float]] = []
    for items in by_robot.values():
        for j, p in enumerate(items):
            if p.kind == "wait":
                continue
            name = role(p.action)
            prev = items[j - 1] if j else None
            if name == "pick":
                ready = max(prev.end if prev else 0.0, carry_out_end.get(p.task - 1, 0.0))
            else:  # the end of the task's previous action (its hold fills the gap)
                prev_move = next(q for q in reversed(items[:j]) if q.kind != "wait")
                ready = prev_move.end
            delay = p.start - ready
            if delay <= 1e-9:
                continue
            pieces: Counter = Counter()
            for blocker, seconds in _pieces(p.action, p.start, ready, calls, index[id(p.action)]):
                pieces[blocker] += seconds
            out += [(name, p.task, blocker, seconds) for blocker, seconds in pieces.items()]
    return out


def _pieces(action: Action, start: float, ready: float, calls: Sequence[tuple], mine: list[int]):
    """The delay of one action cut at its last scan's rejected candidates: (blocker, seconds) pieces."""
    groups: list[tuple[float, list[int]]] = []  # (candidate start, its call indices), last scan only
    for i in reversed(mine):
        s = calls[i][1]
        if s > start + 1e-9:
            continue
        if groups and abs(groups[-1][0] - s) < 1e-9:
            groups[-1][1].append(i)
            continue
        if groups and s > groups[-1][0] or s < ready - 1e-9:
            break  # an earlier scan, or before the ready time
        groups.append((s, [i]))
    groups.reverse()
    cands = [(s, sorted(ix)) for s, ix in groups if s < start - 1e-9]
    out = []
    if not cands or cands[0][0] > ready + 1e-9:
        out.append(("unlogged", (cands[0][0] if cands else start) - ready))
    for k, (s, ix) in enumerate(cands):
        nxt = cands[k + 1][0] if k + 1 < len(cands) else start
        blocked = next((i for i in ix if calls[i][4]), None)
        if blocked is not None:
            out.append((role(calls[blocked][2]), nxt - s))
            continue
        # Clear itself: a later interval of its task was blocked before the next try.
        stop = next((i for i in mine if i > ix[-1]), len(calls))
        later = next((i for i in range(ix[-1] + 1, stop) if calls[i][4]), None)
        if later is None:
            out.append(("other", nxt - s))
        else:
            out.append((f"{role(calls[later][0])}~{role(calls[later][2])}", nxt - s))
    return out


_ENVS: dict[str, Any] = {}


def play(job: dict[str, Any]) -> dict[str, Any]:
    """One planned episode of ``job`` (policy, instance, schedule) with its conflict checks recorded."""
    import gymnasium as gym

    import dual_retrieval_env  # noqa: F401 - registers the env ids
    from baselines.policies.registry import resolve_policy
    from benchmarks.common import quiet_stdout
    from dual_retrieval_env.episode import play_episode

    schedule, motion = job["schedule"], job["motion"]
    with quiet_stdout():
        if (schedule, motion) not in _ENVS:
            env = gym.make("DualRetrieval-v0", n_objects=job["n_objects"], motion=motion, schedule=schedule)
            env.reset(seed=0)  # builds the executor, whose predicate is wrapped below
            _ENVS[(schedule, motion)] = env
        env = _ENVS[(schedule, motion)]
        ex = env.unwrapped._executor
        timed = schedule == "async"
        name = "conflict_at" if timed else "conflict"
        original = getattr(type(ex), name).__get__(ex)
        recorder = Recorder(
            original, timed, sweep=timed and job["sweep"] and motion == "planned", roles=job.get("sweep_roles")
        )
        setattr(ex, name, recorder)  # the schedule is made at reset and takes the wrapper
        tasks: list[dict[str, Any]] = []
        plan = type(ex).plan.__get__(ex)

        def planned(scene: Scene, robot: int, obj: int):
            out = plan(scene, robot, obj)
            if out.ok:  # each plan that succeeds becomes the next task of the schedule
                for before, after in zip(out.motions, out.motions[1:]):
                    recorder.next_motion[id(before)] = after
                entry = time_model.pick_entry_x(scene, robot, obj)
                slot = ex.planner.placed[robot] if motion == "planned" else ex._slots[robot]
                tasks.append({"robot": robot, "obj": obj, "slot": slot, "entry_x": entry})
            return out

        ex.plan = planned
        t0 = time.perf_counter()
        try:
            log = play_episode(env, resolve_policy(job["policy"]), job["seed"], {"scene": job["scene"]})
        finally:
            del ex.plan, ex.__dict__[name]
    sched = env.unwrapped.schedule
    m = log.metrics
    exits = getattr(sched, "_exits", None)  # the timeline's (the steps have none)
    for k, task in enumerate(tasks):
        task["durations"] = [float(d) for d in sched._durations[k]]
        task["shelf_exit"] = None if exits is None or exits[k] is None else float(exits[k])
    calls = [
        [role(a), a.task, role(b), b.task, sb - sa, v, a.duration, b.duration] for a, sa, b, sb, v in recorder.calls
    ]
    return {
        **{k: job[k] for k in ("policy", "schedule", "motion", "n_objects", "episode", "seed", "scene", "split")},
        "success": bool(m["success"]),
        "relocated": int(m["relocated"]),
        "makespan": float(m["makespan"]),
        "lower_bound": float(m["makespan_lower_bound"]),
        "idle_fraction": float(m["idle_fraction"]),
        "conflict_delay": float(m["conflict_delay"]),
        "tasks": tasks,
        "calls": calls,
        "delays": attribute_delays(sched, recorder.calls) if timed else [],
        "sweeps": recorder.sweeps,
        "seconds": time.perf_counter() - t0,
    }


def job_file(data: Path, job: dict[str, Any]) -> Path:
    mode = "" if job["motion"] == "planned" else f"{job['motion']}_"  # planned files keep their names
    name = f"{job['split']}_{mode}{job['schedule']}_{job['policy']}_n{job['n_objects']}_ep{job['episode']:03d}.json"
    return data / name


def collect(jobs: list[dict[str, Any]], data: Path | None, workers: int) -> list[dict[str, Any]]:
    """Every job's record, from ``data`` where it is there already."""
    from tqdm import tqdm

    done, todo = {}, []
    for i, job in enumerate(jobs):
        f = job_file(data, job) if data else None
        if f is not None and f.exists():
            done[i] = json.loads(f.read_text())
        else:
            todo.append(i)
    if data:
        data.mkdir(parents=True, exist_ok=True)
    with Pool(max(1, workers)) as pool, tqdm(total=len(todo), desc="episodes") as bar:
        for i, rec in zip(todo, pool.imap(play, [jobs[i] for i in todo])):
            done[i] = rec
            if data:
                job_file(data, jobs[i]).write_text(json.dumps(rec))
            bar.update()
    return [done[i] for i in range(len(jobs))]


def make_jobs(args: argparse.Namespace) -> list[dict[str, Any]]:
    from baselines.bench.instances import sample_instances

    jobs = []
    splits = [("held_out", args.seed)] + ([("calibration", args.calibration_seed)] if args.calibration_seed else [])
    for split, seed in splits:
        for inst in sample_instances([args.n_objects], args.episodes, seed):
            schedules = ["async"] + (["sync"] if split == "held_out" and args.sync else [])
            for schedule in schedules:
                for policy in args.policies:
                    jobs.append(
                        {
                            "policy": policy,
                            "schedule": schedule,
                            "n_objects": inst.n_objects,
                            "episode": inst.episode,
                            "seed": inst.seed,
                            "scene": inst.scene,
                            "split": split,
                            "motion": args.motion,
                            "sweep": args.sweep,
                            "sweep_roles": args.sweep_roles,
                        }
                    )
    return jobs


# -- the report ----------------------------------------------------------------------------
def _pct(a: float, b: float) -> float:
    return 100.0 * (1.0 - a / b) if b else float("nan")


def makespan_tables(records: list[dict[str, Any]], policies: Sequence[str]) -> str:
    """Makespans per policy and schedule, and the paired reductions (async vs sync, Search vs the others)."""
    from baselines.bench.paired import paired_comparison

    rows, by = [], defaultdict(list)
    for r in records:
        by[(r["policy"], r["schedule"])].append(r)
    for p in policies:
        sync, asy = by.get((p, "sync"), []), by.get((p, "async"), [])
        if not asy:
            continue
        m_a = np.mean([r["makespan"] for r in asy])
        free = np.mean([r["makespan"] - r["conflict_delay"] for r in asy])
        m_s = np.mean([r["makespan"] for r in sync]) if sync else float("nan")
        rows.append(
            [
                p,
                len(asy),
                m_s,
                m_a,
                free,
                _pct(m_a, m_s),
                _pct(free, m_s),
                np.mean([r["conflict_delay"] for r in sync]) if sync else float("nan"),
                np.mean([r["conflict_delay"] for r in asy]),
                np.mean([r["idle_fraction"] for r in sync]) if sync else float("nan"),
                np.mean([r["idle_fraction"] for r in asy]),
                np.mean([r["makespan"] - r["lower_bound"] for r in sync]) if sync else float("nan"),
                np.mean([r["makespan"] - r["lower_bound"] for r in asy]),
                np.mean([r["lower_bound"] for r in asy]),
            ]
        )
    out = [
        "### Makespan (s, mean over the instances) per policy and schedule",
        "",
        table(
            [
                "policy",
                "episodes",
                "sync",
                "async",
                "async, no conflicts",
                "async vs sync (%)",
                "no conflicts vs sync (%)",
                "conflict delay sync",
                "conflict delay async",
                "idle sync",
                "idle async",
                "gap to bound sync",
                "gap to bound async",
                "lower bound",
            ],
            rows,
        ),
    ]
    # Paired: each schedule's policies on the same instances, and each policy's two schedules.
    lines = []
    for schedule in ("sync", "async", "async, no conflicts"):
        src = [r for r in records if r["schedule"] == ("sync" if schedule == "sync" else "async")]
        value = (lambda r: r["makespan"] - r["conflict_delay"]) if schedule.endswith("conflicts") else None
        rs = [{**r, "makespan": value(r) if value else r["makespan"]} for r in src]
        if "search" in {r["policy"] for r in rs}:
            for c in paired_comparison(rs, "search"):
                lines.append([schedule, f"search vs {c['other']}", *_paired_cells(c)])
    for p in policies:
        rs = [
            {**r, "policy": r["schedule"]} for r in records if r["policy"] == p and r["schedule"] in ("sync", "async")
        ]
        if {"sync", "async"} <= {r["policy"] for r in rs}:
            (c,) = paired_comparison(rs, "async")
            lines.append(["", f"{p}: async vs sync", *_paired_cells(c)])
    if lines:
        out += [
            "",
            "### Paired makespan reductions (same instances; wins/ties/losses of the first; sign test)",
            "",
            table(["schedule", "comparison", "pairs", "reduction (%)", "95 % CI", "w/t/l", "sign p"], lines),
        ]
    return "\n".join(out)


def _paired_cells(c: dict[str, Any]) -> list[Any]:
    return [
        c["pairs"],
        c["reduction_pct"],
        f"[{c['ci_low_pct']:.1f}, {c['ci_high_pct']:.1f}]",
        f"{c['wins']}/{c['ties']}/{c['losses']}",
        f"{c['sign_p']:.3g}",
    ]


def _pair_name(a: str, b: str) -> str:
    return f"{a} / {b}"


def check_tables(records: list[dict[str, Any]]) -> str:
    """Every conflict check by the pair of roles (the action placed first), per schedule; and the delays."""
    out = []
    for schedule in ("sync", "async"):
        recs = [r for r in records if r["schedule"] == schedule]
        if not recs:
            continue
        tally: dict[str, list] = defaultdict(lambda: [0, 0, [], set(), set(), 0.0])
        for e, r in enumerate(recs):
            for ra, ta, rb, tb, offset, verdict, *_ in r["calls"]:
                t = tally[_pair_name(ra, rb)]
                t[0] += 1
                t[1] += verdict
                t[3].add((e, ta, ra, tb, rb))
                if verdict:
                    t[2].append(offset)
                    t[4].add((e, ta, ra, tb, rb))
            for delayed, _task, blocker, seconds in r["delays"]:
                tally[_pair_name(delayed, blocker)][5] += seconds
        rows = []
        for name, (n, hits, offsets, pairs, hit_pairs, delay) in sorted(tally.items(), key=lambda kv: -kv[1][5]):
            off = f"{np.median(offsets):+.2f} [{min(offsets):+.2f}, {max(offsets):+.2f}]" if offsets else ""
            rows.append(
                [name, n, hits, 100.0 * hits / n if n else 0.0, len(pairs), len(hit_pairs), off, delay / len(recs)]
            )
        out += [
            f"### Conflict checks, {schedule} ({len(recs)} episodes): the action being placed / the interval checked",
            "",
            table(
                [
                    "roles",
                    "checks",
                    "colliding",
                    "colliding (%)",
                    "pairs",
                    "colliding pairs",
                    "offset of collisions (s): median [range]",
                    "delay charged (s / episode)" if schedule == "async" else "-",
                ],
                rows,
            ),
            "",
        ]
    return "\n".join(out)


def delay_table(records: list[dict[str, Any]]) -> str:
    """The asynchronous delays by the delayed action's role and the interval that blocked it."""
    recs = [r for r in records if r["schedule"] == "async"]
    if not recs:
        return ""
    total: dict[tuple[str, str], list] = defaultdict(lambda: [0.0, set()])
    for e, r in enumerate(recs):
        for delayed, task, blocker, seconds in r["delays"]:
            t = total[(delayed, blocker)]
            t[0] += seconds
            t[1].add((e, task))
    all_delay = sum(t[0] for t in total.values())
    rows = [
        [delayed, blocker, len(actions), seconds / len(recs), 100.0 * seconds / all_delay if all_delay else 0.0]
        for (delayed, blocker), (seconds, actions) in sorted(total.items(), key=lambda kv: -kv[1][0])
    ]
    cd = np.mean([r["conflict_delay"] for r in recs])
    return "\n".join(
        [
            f"### Where the asynchronous delays come from ({len(recs)} episodes, every policy)",
            "",
            "Per action: its start minus its ready time, charged to the interval that blocked each",
            "rejected candidate start (`a~b`: the action was clear, a later interval `a` of its task",
            "was blocked by `b`). These add up action by action, so they exceed the makespan's",
            f"conflict delay ({cd:.2f} s per episode) where delays overlap or the other arm had slack.",
            "",
            table(["delayed action", "blocked by", "actions", "s / episode", "share (%)"], rows),
        ]
    )


# -- the window rule against the planned verdicts ------------------------------------------
#: Kind and payload of each role's geometric-mode action, from its task's pick payload
#: (the entry x) and its carry-out, place and return legs (``time_model.task_motions``).
_GEOMETRIC = {
    "pick": ("pick", lambda m: m[0]),
    "carry_out": ("standby", lambda m: m[1]),
    "place": ("place", lambda m: m[2]),
    "return": ("standby", lambda m: m[3]),
    "wait_grasp": ("wait", lambda m: Hold(m[0], m[1])),
    "wait_standby": ("wait", lambda m: Hold(m[1], m[2])),
    "wait_slot": ("wait", lambda m: Hold(m[2], m[3])),
}

WindowMap = dict[tuple[str, str], tuple[tuple[float, float], tuple[float, float]]]
#: The roles of the arm going into or out of the shelf: the first of a window's pair.
MOVERS = time_model.MOVERS


class Point(NamedTuple):
    """One planned verdict: two actions (geometric-mode payloads) at their start times."""

    scene: Scene
    a: Action
    start_a: float
    b: Action
    start_b: float
    verdict: bool
    source: str  # "check" (the timeline's own) or "sweep"


def geometric_action(record: dict[str, Any], name: str, task: int, duration: float) -> Action:
    """The geometric-mode action of a planned one: its robot, task and duration, the payloads
    :func:`time_model.task_motions` gives its task (entry x, place slot)."""
    t = record["tasks"][task]
    entry = t["entry_x"]
    motions = (entry, *(time_model.Leg(r, entry, t["slot"]) for r in ("carry_out", "place", "return")))
    kind, payload = _GEOMETRIC[name]
    return Action(t["robot"], kind, t["obj"], duration, task, payload(motions))


def points(records: Sequence[dict[str, Any]]) -> list[Point]:
    """Every planned verdict of the asynchronous records: the timeline's checks and the sweeps."""
    out = []
    for r in records:
        if r["schedule"] != "async" or r.get("motion", "planned") != "planned":
            continue
        scene = Scene.from_dict(r["scene"])
        for ra, ta, rb, tb, offset, verdict, da, db in r["calls"]:
            a, b = geometric_action(r, ra, ta, da), geometric_action(r, rb, tb, db)
            out.append(Point(scene, a, 0.0, b, offset, verdict, "check"))
        for sw in r["sweeps"]:
            a = geometric_action(r, sw["a"]["role"], sw["a"]["task"], sw["a"]["duration"])
            b = geometric_action(r, sw["b"]["role"], sw["b"]["task"], sw["b"]["duration"])
            for x, verdict in sw["points"]:
                sa, sb = (x, 0.0) if sw["probe"] else (0.0, x)  # a probe: the hold at x; else offset x
                if shelf_allows(r, sw, sa, sb):
                    out.append(Point(scene, a, sa, b, sb, verdict, "sweep"))
    return out


def shelf_allows(record: dict[str, Any], sweep: dict[str, Any], start_a: float, start_b: float) -> bool:
    """Whether the shelf rule lets a swept pair run at these starts.

    A later task's pick, or its hold at the grasp, beside an earlier task's carry-out
    starts only once that object has left the shelf (the task's recorded
    ``shelf_exit``); every other pair may run at any offset.
    """
    for (c, sc), (m, sm) in (
        ((sweep["a"], start_a), (sweep["b"], start_b)),
        ((sweep["b"], start_b), (sweep["a"], start_a)),
    ):
        if c["role"] == "carry_out" and m["role"] in ("pick", "wait_grasp") and m["task"] > c["task"]:
            out = record["tasks"][c["task"]].get("shelf_exit")
            return sm >= sc + (c["duration"] if out is None else out) - 1e-9
    return True


def pair_label(p: Point) -> str:
    """The two roles, the arm going in or out of the shelf first."""
    ra, rb = time_model.action_role(p.a), time_model.action_role(p.b)
    order = ("pick", "carry_out", "wait_grasp", "wait_standby", "place", "return", "wait_slot")
    return " / ".join(sorted((ra, rb), key=order.index))


def whole_overlap(scene: Scene, a: Action, start_a: float, b: Action, start_b: float) -> bool:
    """The rule the window replaced: ``actions_conflict`` over the whole overlap of the two intervals."""
    lo, hi = max(start_a, start_b), min(start_a + a.duration, start_b + b.duration)
    return hi > lo and time_model.actions_conflict(scene, a, b)


def confusion(pts: Sequence[Point], rule: Callable[..., bool]) -> tuple[int, int, int, int]:
    """(TP, FP, FN, TN) of ``rule`` against the planned verdicts."""
    tp = fp = fn = tn = 0
    for p in pts:
        pred = bool(rule(p.scene, p.a, p.start_a, p.b, p.start_b))
        tp += pred and p.verdict
        fp += pred and not p.verdict
        fn += p.verdict and not pred
        tn += not (pred or p.verdict)
    return tp, fp, fn, tn


def fit_windows(pts: Sequence[Point], step: float = 0.05) -> WindowMap:
    """Per pair of roles, the windows that make the fewest wrong verdicts on the sweeps of ``pts``.

    Only pairs whose arm going in or out (a pick, a carry-out, the hold between them)
    passes on the other robot's side (``time_model.crosses``) can conflict; for
    those the two windows (fractions of each duration; a hold's is all of it) are
    searched on a grid of ``step``, the errors (false positives plus false negatives) of
    every cell counted at once. Ties go to the widest windows (the cautious side outside
    the data). A pair is kept only if its best windows catch more of its collisions than
    they miss: otherwise it never conflicts (e.g. a carry-out beside a place, whose few
    collisions no window separates from the many clear offsets).
    """
    grid = np.round(np.arange(0.0, 1.0 + step / 2, step), 6)
    groups: dict[tuple[str, str], list] = defaultdict(list)
    for p in pts:
        if p.source != "sweep":
            continue
        m, o, sm, so = (p.a, p.b, p.start_a, p.start_b)
        rm, ro = time_model.action_role(m), time_model.action_role(o)
        # The mover first; of two movers (a pick beside a carry-out), the one first in MOVERS.
        if rm not in MOVERS or (ro in MOVERS and MOVERS.index(ro) < MOVERS.index(rm)):
            m, o, sm, so, rm, ro = o, m, so, sm, ro, rm
        if rm not in MOVERS:
            continue
        side = time_model.crosses(p.scene, m, o)
        groups[(rm, ro)].append((sm, m.duration, so, o.duration, p.verdict, side))
    out: WindowMap = {}
    for key, rows in sorted(groups.items()):
        rows = np.array(rows, dtype=float)
        side = rows[:, 5] > 0
        # Collisions of pairs entering on their own side are misses whatever the windows.
        found = _best_windows(key, rows[side, :5], grid, missed=int(rows[~side, 4].sum()))
        if found is not None:
            out[key] = found
    return out


def _best_windows(key: tuple[str, str], rows: np.ndarray, grid: np.ndarray, missed: int):
    """:func:`fit_windows` for one pair of roles: its (start_m, d_m, start_o, d_o, verdict) rows
    entering on the other's side, and the number of its collisions on its own side."""
    sm, dm, so, do, y = rows.T
    positives = y.sum() + missed
    if not y.any():
        return None
    gm = grid if not key[0].startswith("wait") else np.array([0.0, 1.0])
    go = grid if not key[1].startswith("wait") else np.array([0.0, 1.0])
    # The windows [sm + m0 dm, sm + m1 dm] and [so + o0 do, so + o1 do] overlap when
    # both halves hold: (P, m0, o1) and (P, o0, m1); a product over P counts them.
    first = (sm[:, None, None] + gm[None, :, None] * dm[:, None, None]) < (
        so[:, None, None] + go[None, None, :] * do[:, None, None]
    )
    second = (so[:, None, None] + go[None, :, None] * do[:, None, None]) < (
        sm[:, None, None] + gm[None, None, :] * dm[:, None, None]
    )
    f2 = first.reshape(len(y), -1).astype(float)
    s2 = second.reshape(len(y), -1).astype(float)
    tp = (f2 * y[:, None]).T @ s2
    errors = (f2.T @ s2 - tp) + (y.sum() - tp)
    n_m, n_o = len(gm), len(go)
    m0, o1, o0, m1 = np.meshgrid(gm, go, go, gm, indexing="ij")
    width = ((m1 - m0) + (o1 - o0)).reshape(n_m * n_o, n_o * n_m)
    valid = ((m1 > m0) & (o1 > o0)).reshape(n_m * n_o, n_o * n_m)
    i, j = np.unravel_index(int(np.argmin(np.where(valid, errors - 1e-6 * width, np.inf))), errors.shape)
    if errors[i, j] + missed >= positives or tp[i, j] <= positives - tp[i, j]:
        return None
    a0, b1 = divmod(int(i), n_o)
    b0, a1 = divmod(int(j), n_m)
    return (float(gm[a0]), float(gm[a1])), (float(go[b0]), float(go[b1]))


def window_tables(records: list[dict[str, Any]]) -> str:
    """Precision and recall of the rules on calibration and held-out points; the refitted windows."""
    splits = [
        (name, points([r for r in records if r["split"] == split]))
        for name, split in (("calibration", "calibration"), ("held out", "held_out"))
    ]
    if not any(pts for _, pts in splits):
        return ""
    calib = splits[0][1]
    fitted = fit_windows(calib) if calib else {}
    rules: dict[str, Callable[..., bool]] = {
        "whole overlap (before)": whole_overlap,
        "window (time_model)": time_model.actions_conflict_at,
    }
    if fitted:
        rules["window (refitted here)"] = lambda *args: time_model.actions_conflict_at(*args, windows=fitted)
    rows = [
        [split, "timeline's checks" if source == "check" else "offset sweeps", name, *_rates(sub, rule)]
        for split, pts in splits
        for source in ("check", "sweep")
        if (sub := [p for p in pts if p.source == source])
        for name, rule in rules.items()
    ]
    header = ["instances", "points", "rule", "n", "planned collide", "TP", "FP", "FN"]
    out = [
        "### Geometric mode's conflict rule against the planned verdicts (same pairs, same offsets)",
        "",
        table([*header, "precision (%)", "recall (%)", "agree (%)"], rows),
        "",
        "### Per pair of roles (offset sweeps): whole overlap against the window rule of time_model",
        "",
        table(
            ["instances", "roles", "n", "planned collide"]
            + [f"{r} {c}" for r in ("whole", "window") for c in ("TP", "FP", "FN")],
            _per_pair(splits),
        ),
    ]
    if fitted:
        lines = ",\n".join(f"    {k!r}: {v!r}" for k, v in fitted.items())
        out += [
            "",
            "Windows refitted on the calibration instances (`CONFLICT_WINDOWS`):",
            "",
            "```python",
            "{",
            lines,
            "}",
            "```",
        ]
    return "\n".join(out)


def _rates(pts: Sequence[Point], rule: Callable[..., bool]) -> list[Any]:
    """n, planned collisions, TP, FP, FN, precision, recall and agreement (%) of ``rule``."""
    tp, fp, fn, tn = confusion(pts, rule)
    return [
        len(pts),
        tp + fn,
        tp,
        fp,
        fn,
        100.0 * tp / max(tp + fp, 1),
        100.0 * tp / max(tp + fn, 1),
        100.0 * (tp + tn) / len(pts),
    ]


def _per_pair(splits: Sequence[tuple[str, list[Point]]]) -> list[list[Any]]:
    """Per split and pair of roles, the sweeps' TP, FP and FN of the two rules."""
    rows = []
    for split, pts in splits:
        by: dict[str, list[Point]] = defaultdict(list)
        for p in pts:
            if p.source == "sweep":
                by[pair_label(p)].append(p)
        for label, sub in sorted(by.items()):
            cells = [n for rule in (whole_overlap, time_model.actions_conflict_at) for n in confusion(sub, rule)[:3]]
            rows.append([split, label, len(sub), sum(p.verdict for p in sub), *cells])
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=12, help="instances per split")
    parser.add_argument("--n-objects", type=int, default=20)
    parser.add_argument("--seed", type=int, default=202, help="bench seed of the reported (held-out) instances")
    parser.add_argument("--calibration-seed", type=int, default=None, help="bench seed of the calibration instances")
    parser.add_argument("--policies", nargs="+", default=list(POLICIES))
    parser.add_argument(
        "--motion", choices=("planned", "geometric"), default="planned", help="geometric: the rule's own conflicts"
    )
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--data", type=Path, default=None, help="directory of per-episode JSON records")
    parser.add_argument("--no-sync", dest="sync", action="store_false", help="skip the synchronised episodes")
    parser.add_argument("--no-sweep", dest="sweep", action="store_false", help="skip the offset sweeps")
    parser.add_argument(
        "--sweep-roles",
        nargs="+",
        default=None,
        metavar="A/B",
        help="sweep only pairs of these roles, e.g. pick/carry_out (default: every pair)",
    )
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    records = collect(make_jobs(args), args.data, args.workers)
    held = [r for r in records if r["split"] == "held_out"]
    print(
        f"\n{len(held) // max(1, len({(r['policy'], r['schedule']) for r in held}))} instances of N = {args.n_objects} "
        f"(bench seed {args.seed}), motion {args.motion}, policies {', '.join(args.policies)}\n"
    )
    print(makespan_tables(held, args.policies))
    print()
    print(check_tables(held))
    print(delay_table(held))
    if args.motion == "planned":
        print()
        print(window_tables(records))
    print(f"\n{len(records)} episodes, wall time {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
