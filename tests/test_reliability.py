"""Reliability: malformed scenes, long random soaks, cross-process determinism,
make/close cycles, and the CLI's bad inputs.

The default suite runs the property tests, the determinism check, 500 make/close
cycles and the CLI checks (about a minute and a half on 2 cores); ``pytest -m slow``
runs the 1,000-episode soak (about 7 minutes).
"""

from __future__ import annotations

import copy
import gc
import json
import math
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import dual_retrieval_env  # noqa: F401  (registers the id)
from baselines.cli import main as cli_main
from dual_retrieval_env.sim.bullet import open_connections
from dual_retrieval_env.world.scene import Scene

ROOT = Path(__file__).resolve().parents[1]
MAX_OBJECTS = 12
TOP_KEYS = ("shelf", "robots", "objects", "target", "removed", "failed")
FIELD = re.compile(r"\b(shelf|robots|objects|target|removed|failed|scene)\b")
#: A valid base scene (8 objects) the mutations start from.
BASE = Scene.sample(8, np.random.default_rng(11)).to_dict()
INVALIDATES = {
    "shelf": {"objects", "robots"},
    "objects": {"target", "removed", "failed"},
    "robots": {"failed"},
}
PROPERTY = settings(
    max_examples=250,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) / 1024 for line in f if line.startswith("VmRSS:"))


# -- property tests: malformed scene dicts --------------------------------------------
@pytest.fixture(scope="module")
def env():
    e = gym.make("DualRetrieval-v0", n_objects=8, max_objects=MAX_OBJECTS, motion="geometric").unwrapped
    yield e
    e.close()


def json_garbage() -> st.SearchStrategy:
    """Any JSON-like value, nested."""
    leaves = (
        st.none() | st.booleans() | st.integers(-(10**30), 10**30) | st.floats(allow_nan=True) | st.text(max_size=8)
    )
    return st.recursive(
        leaves,
        lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4),
        max_leaves=12,
    )


BAD_NUMBERS = st.sampled_from([math.nan, math.inf, -math.inf, -1.0, 0.0, -1e-9, 1e308, -1e308, 1e-300])
BAD_VALUES = json_garbage() | BAD_NUMBERS | st.sampled_from([True, False, "0.3", [0.1], {"x": 0.1}, b"0", 1 + 2j])


@st.composite
def mutated_scene(draw):  # noqa: C901 - one branch per mutation
    """The base scene with one to three damaging edits; returns (dict, top-level keys touched)."""
    d = copy.deepcopy(BASE)
    touched = set()
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(
            st.sampled_from(
                [
                    "drop_key",
                    "replace_top",
                    "shelf_field",
                    "robot_field",
                    "object_field",
                    "object_key",
                    "overlap",
                    "out_of_shelf",
                    "target",
                    "removed",
                    "failed",
                    "nested",
                    "resize",
                    "robot_inside",
                ]
            )
        )
        objs = d.get("objects")
        has_objs = isinstance(objs, list) and objs and all(isinstance(o, dict) for o in objs)
        if kind == "drop_key":
            key = draw(st.sampled_from(TOP_KEYS[:4]))
            d.pop(key, None)
            touched.add(key)
        elif kind == "replace_top":
            key = draw(st.sampled_from(TOP_KEYS))
            d[key] = draw(BAD_VALUES)
            touched.add(key)
        elif kind == "shelf_field" and isinstance(d.get("shelf"), dict):
            d["shelf"][draw(st.sampled_from(["width", "depth", "height"]))] = draw(BAD_VALUES | st.floats(-2, 2))
            touched.add("shelf")
        elif kind == "robot_field" and isinstance(d.get("robots"), list) and d["robots"]:
            r = d["robots"][draw(st.integers(0, len(d["robots"]) - 1))]
            if isinstance(r, dict):
                r[draw(st.sampled_from(["x", "y"]))] = draw(BAD_VALUES | st.floats(-3, 3))
                touched.add("robots")
        elif kind == "robot_inside" and isinstance(d.get("robots"), list) and d["robots"]:
            d["robots"][0] = {"x": draw(st.floats(-0.5, 0.5)), "y": draw(st.floats(0, 0.5))}
            touched.add("robots")
        elif kind == "object_field" and has_objs:
            o = objs[draw(st.integers(0, len(objs) - 1))]
            o[draw(st.sampled_from(["x", "y", "radius", "height"]))] = draw(BAD_VALUES | st.floats(-1, 1))
            touched.add("objects")
        elif kind == "object_key" and has_objs:
            objs[draw(st.integers(0, len(objs) - 1))].pop(draw(st.sampled_from(["x", "y", "radius", "height"])), None)
            touched.add("objects")
        elif kind == "overlap" and has_objs and len(objs) >= 2:
            i, j = draw(st.integers(0, len(objs) - 1)), draw(st.integers(0, len(objs) - 1))
            objs[j] = dict(objs[i], x=_num(objs[i].get("x")) + draw(st.floats(-0.02, 0.02)))
            touched.add("objects")
        elif kind == "out_of_shelf" and has_objs:
            o = objs[draw(st.integers(0, len(objs) - 1))]
            o[draw(st.sampled_from(["x", "y"]))] = draw(st.sampled_from([-0.6, 0.6, -0.01, 0.52, 5.0, -5.0]))
            touched.add("objects")
        elif kind == "target":
            d["target"] = draw(st.sampled_from([-1, 8, 12, 10**9, 1.0, "0", None, True, [0]]) | st.integers(-3, 15))
            touched.add("target")
        elif kind == "removed":
            d["removed"] = draw(st.lists(st.integers(-2, 14), max_size=5) | BAD_VALUES)
            touched.add("removed")
        elif kind == "failed":
            pair = st.lists(st.integers(-1, 13), min_size=0, max_size=3) | BAD_VALUES
            d["failed"] = draw(st.lists(pair, max_size=3) | BAD_VALUES)
            touched.add("failed")
        elif kind == "nested":
            path = draw(st.sampled_from(TOP_KEYS))
            d[path] = {"nested": [d.get(path), draw(json_garbage())]}
            touched.add(path)
        elif kind == "resize" and has_objs:
            keep = draw(st.integers(0, MAX_OBJECTS + 3))
            extra = [dict(objs[-1]) for _ in range(max(0, keep - len(objs)))]
            d["objects"] = (objs + extra)[:keep]
            touched.add("objects")
    return d, touched


def _num(v) -> float:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else 0.0


@st.composite
def valid_scene(draw):
    """A random valid scene: random sizes, random placements kept only if they fit."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n = draw(st.integers(1, MAX_OBJECTS))
    shelf = {
        "width": draw(st.floats(0.3, 2.0)),
        "depth": draw(st.floats(0.2, 1.0)),
        "height": draw(st.floats(0.3, 1.5)),
    }
    objects = []
    for _ in range(40 * n):
        if len(objects) == n:
            break
        r = float(rng.uniform(0.005, 0.08))
        x = float(rng.uniform(-shelf["width"] / 2 + r, shelf["width"] / 2 - r)) if shelf["width"] > 2 * r else None
        y = float(rng.uniform(r, shelf["depth"] - r)) if shelf["depth"] > 2 * r else None
        if x is None or y is None:
            continue
        if all(math.hypot(x - o["x"], y - o["y"]) >= r + o["radius"] for o in objects):
            objects.append({"x": x, "y": y, "radius": r, "height": float(rng.uniform(0.01, shelf["height"]))})
    if not objects:
        objects = [{"x": 0.0, "y": shelf["depth"] / 2, "radius": 0.01, "height": 0.01}]
    robots = [{"x": draw(st.floats(-2, 2)), "y": draw(st.floats(-2, -0.01))} for _ in range(2)]
    d = {"shelf": shelf, "robots": robots, "objects": objects, "target": draw(st.integers(0, len(objects) - 1))}
    if draw(st.booleans()):
        d["removed"] = sorted(draw(st.sets(st.integers(0, len(objects) - 1), max_size=3)))
    if draw(st.booleans()):
        d["failed"] = [[draw(st.integers(0, 1)), draw(st.integers(0, len(objects) - 1))] for _ in range(2)]
    return d


def reset_or_value_error(env, d, touched=None) -> bool:
    """Reset with scene ``d``; True if it worked. Only a ValueError naming a field may escape."""
    try:
        obs, info = env.reset(options={"scene": d})
    except ValueError as e:
        msg = str(e)
        assert FIELD.search(msg), f"ValueError does not name a field: {msg!r}"
        if touched:
            # The message names an edited key, or one whose check the edit invalidated:
            # a smaller shelf puts objects outside it, fewer objects or robots leave the
            # target, removed and failed indices out of range.
            allowed = set(touched)
            for key, follows in INVALIDATES.items():
                if key in touched:
                    allowed |= follows
            names = set(FIELD.findall(msg))
            assert names & allowed, f"{msg!r} names none of {sorted(allowed)}"
        return False
    assert env.observation_space.contains(obs)
    mask = info["action_mask"]
    assert mask.shape == (env.action_space.n,)
    if mask.any():  # the episode must be playable: one valid step
        _, _, term, trunc, info = env.step(int(np.flatnonzero(mask)[0]))
        assert not info["invalid_action"]
    return True


@PROPERTY
@given(mutated_scene())
def test_malformed_scene_raises_value_error_naming_the_field(env, case):
    d, touched = case
    reset_or_value_error(env, d, touched)


@PROPERTY
@given(valid_scene())
def test_random_valid_scenes_reset_and_play(env, d):
    # Sizes, robots and shelves far from the defaults: reset works, or says why.
    reset_or_value_error(env, d)


@settings(max_examples=150, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(json_garbage() | st.dictionaries(st.sampled_from(TOP_KEYS), json_garbage(), max_size=6))
def test_arbitrary_json_garbage_is_rejected_cleanly(env, d):
    if isinstance(d, (str, bytes)) or d is None:  # a str would be read as a path, None as "no scene"
        d = {"scene": d}
    assert not reset_or_value_error(env, d)


@settings(max_examples=100, deadline=None, derandomize=True)
@given(st.text(max_size=30))
def test_any_path_string_is_rejected_naming_the_scene_file(env, path):
    # A str is read as a path: a missing file, a directory, NUL bytes, ... all ValueError.
    with pytest.raises(ValueError, match="scene"):
        env.reset(options={"scene": os.path.join("/nonexistent-dir", path) if path.strip() else path})


def test_corrupt_scene_files_raise_value_error(env, tmp_path):
    cases = {
        "deep.json": "[" * 100_000,  # json recurses: RecursionError unless caught
        "binary.json": b"\xff\xfe\x00\x81",
        "empty.json": "",
        "array.json": "[1, 2]",
        "nan.json": json.dumps({**BASE, "target": float("nan")}),
        "truncated.json": json.dumps(BASE)[:-5],
    }
    for name, text in cases.items():
        p = tmp_path / name
        p.write_bytes(text if isinstance(text, bytes) else text.encode())
        with pytest.raises(ValueError):
            env.reset(options={"scene": p})
    with pytest.raises(ValueError):
        env.reset(options={"scene": tmp_path})  # a directory
    with pytest.raises(ValueError):
        env.reset(options={"scene": tmp_path / "missing.json"})


# -- soak ------------------------------------------------------------------------------
def play_random_episode(env, seed: int) -> None:
    """One episode of random masked actions, with every metric checked."""
    rng = np.random.default_rng(seed)
    obs, info = env.reset(seed=seed)
    total, failed_steps, steps = 0.0, 0, 0
    while True:
        mask = info["action_mask"]
        assert mask.any(), "a live episode has no valid action"
        obs, reward, term, trunc, info = env.step(int(rng.choice(np.flatnonzero(mask))))
        steps += 1
        total += reward
        failed_steps += bool(info["motion_failed"])
        assert not info["invalid_action"]
        if term or trunc:
            break
    assert term and not trunc, f"seed {seed}: truncated after {steps} steps"
    m = info["metrics"]
    assert m["relocated"] == len(m["allocation"])
    assert 0 <= m["turn_takings"] <= max(0, m["relocated"] - 1)
    assert m["replans"] == failed_steps
    assert m["relocated"] + m["replans"] == steps
    if m["relocated"]:
        assert m["makespan"] > 0 and math.isclose(-total, m["makespan"], rel_tol=1e-9, abs_tol=1e-9)
    else:
        assert m["makespan"] == 0 and not m["success"]
    scene = info["scene"]
    if m["success"]:
        assert m["allocation"][-1][0] == scene.target and not scene.target_present
    else:  # failure: the target is still there and motion failures closed every pair
        assert scene.target_present and m["replans"] > 0 and not info["action_mask"].any()
    if env.unwrapped.motion == "geometric":
        assert m["success"] and m["replans"] == 0


#: 1,000 episodes in all: planned mode costs ~2-20 s an episode, so 50 planned, 950 tgraph.
SOAK = {"geometric": 950, "planned": 50}


@pytest.mark.slow
@pytest.mark.parametrize("motion", ["geometric", pytest.param("planned", marks=pytest.mark.planned)])
def test_soak_random_masked_episodes(motion):
    """1,000 random-masked-action episodes over N = 2..30: 950 in geometric mode and, since
    a planned episode takes seconds, 50 in planned mode (about 10-15 min together).

    No exception, every episode terminates, and the metrics agree: relocated ==
    len(allocation), turn_takings <= relocated - 1, makespan > 0 (= minus the return),
    replans == steps with ``info["motion_failed"]``.
    """
    count, env, n_env = SOAK[motion], None, None
    try:
        for k in range(count):
            n = 2 + k * 29 // count  # N sweeps 2..30, one env per N
            if n != n_env:
                if env is not None:
                    env.close()
                env, n_env = gym.make("DualRetrieval-v0", n_objects=n, motion=motion), n
            play_random_episode(env, seed=10_000 + k)
    finally:
        if env is not None:
            env.close()
    assert open_connections(1024) == []


# -- determinism across processes --------------------------------------------------------
#: One episode as data (``episode(...)``), for the script below and for this process.
EPISODE_SOURCE = textwrap.dedent(
    """
    import json, sys
    import gymnasium as gym, numpy as np
    import dual_retrieval_env
    from baselines import make_policy

    def episode(n, seed, motion, policy, env_id="DualRetrieval-v0"):
        env = gym.make(env_id, n_objects=n, motion=motion)
        obs, info = env.reset(seed=seed)
        pol = make_policy(policy)
        pol.reset(seed=seed)
        rewards, obs_sum = [], 0.0
        while True:
            a = pol(obs, info)
            obs, r, term, trunc, info = env.step(a)
            rewards.append(r)
            obs_sum += float(sum(np.sum(v, dtype=np.float64) for v in obs.values()))
            if term or trunc:
                break
        env.close()
        m = {k: v for k, v in info["metrics"].items() if not k.startswith("planning_time")}
        m["allocation"] = [list(map(int, t)) for t in m["allocation"]]
        return {"n": n, "seed": seed, "motion": motion, "policy": policy, "env_id": env_id, "metrics": m,
                "rewards": [repr(float(r)) for r in rewards], "obs_sum": repr(obs_sum),
                "scene": info["scene"].to_dict()}
    """
)
#: The async episodes of :data:`DETERMINISM_SCRIPT` that run geometric (no simulator): played here too.
ASYNC_EPISODES = [(n, 0, "geometric", p, "DualRetrieval-v1") for n in (12, 20) for p in ("search", "makespan")]
DETERMINISM_SCRIPT = EPISODE_SOURCE + textwrap.dedent(
    f"""
    out = [episode(n, s, "geometric", p) for n in (5, 12, 20) for s in (0, 1) for p in ("random", "search", "greedy")]
    out.append(episode(6, 0, "planned", "search"))
    # the asynchronous id: its timeline and the makespan policy's timelines too
    out += [episode(*args) for args in {ASYNC_EPISODES!r}]
    out.append(episode(6, 0, "planned", "search", "DualRetrieval-v1"))
    sys.stdout.write("\\nRESULT " + json.dumps(out, sort_keys=True) + "\\n")
    """
)


def test_same_seed_is_identical_across_processes():
    # Different hash seeds too: no result may depend on set/dict iteration of strings.
    procs = []
    for hash_seed in ("1", "2"):
        env = {
            **os.environ,
            "PYTHONHASHSEED": hash_seed,
            "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
        }
        procs.append(
            subprocess.Popen(
                [sys.executable, "-c", DETERMINISM_SCRIPT],
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
                env=env,
                cwd=ROOT,
            )
        )
    results = []
    for p in procs:
        out, err = p.communicate(timeout=600)
        assert p.returncode == 0, err[-2000:]
        line = next(line for line in out.splitlines() if line.startswith("RESULT "))
        results.append(json.loads(line[len("RESULT ") :]))
    a, b = results
    assert len(a) == len(b) == 24
    for x, y in zip(a, b):
        assert x == y, f"differs: N={x['n']} seed={x['seed']} {x['motion']} {x['policy']} {x['env_id']}"
    planned = [x for x in a if x["motion"] == "planned"]
    assert all(x["metrics"]["relocated"] > 0 for x in planned)
    # and the same in this process as in those two
    space: dict = {}
    exec(EPISODE_SOURCE, space)
    here = [json.loads(json.dumps(space["episode"](*args), sort_keys=True)) for args in ASYNC_EPISODES]
    assert here == [x for x in a if x["env_id"] == "DualRetrieval-v1" and x["motion"] == "geometric"]


# -- make / close cycles -----------------------------------------------------------------
def make_close_cycles(cycles: int) -> tuple[float, list[int]]:
    """gym.make / reset / step / close, with a render every 20th cycle and a planned
    reset every 50th (both open a pybullet client); RSS growth after warm-up (MiB)."""
    rng = np.random.default_rng(0)
    start = None
    for k in range(cycles):
        if k == 10:
            gc.collect()
            start = rss_mb()
        planned = k % 50 == 7
        render = k % 20 == 3
        env = gym.make(
            "DualRetrieval-v0",
            n_objects=6 + k % 5,
            motion="planned" if planned else "geometric",
            render_mode="rgb_array" if render else None,
            render_size=(48, 36),
        )
        try:
            _, info = env.reset(seed=k)
            if render:
                frame = env.render()
                assert frame.shape == (36, 48, 3)
            if not planned:
                env.step(int(rng.choice(np.flatnonzero(info["action_mask"]))))
        finally:
            env.close()
    gc.collect()
    return rss_mb() - start, open_connections(1024)


def test_make_close_cycles_500():
    # ~20 s on 2 cores (35 of the 500 cycles open a pybullet client), so it stays in
    # the default suite. In a fresh process: this one's resident size also moves with
    # what the earlier tests left in its heap (the environment, banks included, is inherited).
    code = "import json, test_reliability as t; print('RESULT', json.dumps(t.make_close_cycles(500)))"
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=Path(__file__).parent, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr[-2000:]
    line = next(line for line in done.stdout.splitlines() if line.startswith("RESULT "))
    growth, still_open = json.loads(line[len("RESULT ") :])
    assert still_open == []
    assert growth < 50, f"RSS grew by {growth:.1f} MiB over 500 make/close cycles"


# -- CLI bad inputs (what tests/test_cli.py does not cover yet) ----------------------------
TINY = [
    "bench",
    "--n-objects",
    "5",
    "--episodes",
    "1",
    "--motion",
    "geometric",
    "--no-progress",
    "--policies",
    "greedy",
]


def one_line_error(capsys) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("dual-retrieval: error:"), err
    assert "Traceback" not in err
    return err


@pytest.mark.parametrize(
    "argv, message",
    [
        (TINY + ["--episodes", "-1"], "positive integer"),
        (TINY + ["--episodes", "two"], "positive integer"),
        (["run", "--policy", "nope", "--motion", "geometric"], "unknown policy 'nope'"),
        (["run", "--n-objects", "-2", "--motion", "geometric"], "positive integer"),
        (["run", "--scene", "/nonexistent/scene.json", "--motion", "geometric"], "does not exist"),
        (TINY + ["--scenes", "/nonexistent/dir"], "does not exist"),
        (["bench", "--bogus-flag"], "unrecognized"),
        (["frobnicate"], "invalid choice"),
    ],
)
def test_cli_bad_input_exits_2(tmp_path, capsys, argv, message):
    assert (
        cli_main(argv + (["--out", str(tmp_path / "o")] if argv[0] == "bench" and "--bogus-flag" not in argv else []))
        == 2
    )
    assert message in one_line_error(capsys)


@pytest.mark.parametrize("content", ["[" * 100_000, b"\xff\xfe\x00", "", "[1, 2]", '{"shelf": 3}'])
@pytest.mark.parametrize("command", ["bench", "run"])
def test_cli_corrupt_scene_files_exit_2(tmp_path, capsys, content, command):
    bad = tmp_path / "bad.json"
    bad.write_bytes(content if isinstance(content, bytes) else content.encode())
    if command == "bench":
        argv = TINY + ["--scenes", str(bad), "--out", str(tmp_path / "o")]
    else:
        argv = ["run", "--scene", str(bad), "--motion", "geometric"]
    assert cli_main(argv) == 2
    assert "bad.json" in one_line_error(capsys)


def test_cli_empty_scene_directory_exits_2(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert cli_main(TINY + ["--scenes", str(tmp_path / "empty"), "--out", str(tmp_path / "o")]) == 2
    assert "no scene files" in one_line_error(capsys)


@pytest.mark.parametrize("case", ["unwritable", "corrupt", "negative"])
def test_cli_subprocess_has_no_traceback(tmp_path, case):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000)
    extra = {
        "unwritable": ["--out", str(blocker / "sub")],
        "corrupt": ["--scenes", str(deep), "--out", str(tmp_path / "o")],
        "negative": ["--episodes", "-5", "--out", str(tmp_path / "o")],
    }[case]
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.run(
        [sys.executable, "-m", "dual_retrieval_env", *TINY, *extra],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=120,
    )
    assert proc.returncode == 2, proc.stderr[-2000:]
    err = proc.stderr.strip()
    assert "Traceback" not in err and err.count("\n") == 0 and err.startswith("dual-retrieval: error:"), err
