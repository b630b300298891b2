"""Where a 2-worker async vector env's time goes (geometric mode).

    python -m benchmarks.vector_diag            # N = 12, 8 s of vector steps
    python -m benchmarks.vector_diag --per-worker 4   # also the batched env, 4 envs per worker

Prints, for one ``gym.make_vec(..., num_envs=2, vectorization_mode="async")`` run with
masks from ``infos["action_mask"]``:

* how busy each worker and the main process were (CPU seconds from
  ``/proc/<pid>/stat`` over the wall time): lockstep idles a worker while the other
  one resets;
* the threads of each process and their CPU seconds (an idle BLAS pool thread shows
  ~0 s: no oversubscription);

(with ``--per-worker K``, the same for the batched vector env, K envs per worker);
and, for one env in this process, what a vector step adds per worker: pickling the
step's reply (the ``info`` dict with its ``Scene`` snapshot), writing the observation
to shared memory, and the main process's unpickling and info merging.

With ``--pool``, the experiment behind the diagnosis: one env and the 2-worker async
vector env, alternating, both resetting from scenes sampled before the timer
(``options={"scene": ...}``, T-graph caches cleared after sampling), so a reset costs
little more than a step. If resets are what holds the lockstep back, the vector env's
ratio over one env rises towards the machine's own two-process ceiling.
"""

from __future__ import annotations

import argparse
import os
import pickle
import time
import timeit

import gymnasium as gym
import numpy as np
from gymnasium.vector import VectorEnv
from gymnasium.vector.utils import create_shared_memory, write_to_shared_memory

import dual_retrieval_env  # noqa: F401  (registers the id)
from benchmarks.common import play_vector, quiet_stdout
from benchmarks.vector_bench import make as make_vector
from dual_retrieval_env import Scene
from dual_retrieval_env.world import memo


def cpu_seconds(pid: int, tid: int | None = None) -> float:
    """User + system CPU seconds of a process (or one of its threads)."""
    path = f"/proc/{pid}/stat" if tid is None else f"/proc/{pid}/task/{tid}/stat"
    with open(path) as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def thread_cpu(pid: int) -> list[float]:
    """CPU seconds of every thread of ``pid``."""
    return [round(cpu_seconds(pid, int(t)), 2) for t in sorted(os.listdir(f"/proc/{pid}/task"), key=int)]


def busy(n: int, seconds: float, seed: int = 0, per_worker: int | None = None) -> dict:
    """Busy fractions and threads of the workers and the main process over a vector run.

    ``per_worker=K``: the batched vector env with K envs per worker (``benchmarks.vector_bench.make``).
    """
    with quiet_stdout():
        envs = make(n, per_worker)
        _, infos = envs.reset(seed=seed)
    pids = [p.pid for p in envs.processes] + [os.getpid()]
    rng = np.random.default_rng(seed)
    c0 = [cpu_seconds(p) for p in pids]
    try:
        steps, wall = play_vector(envs, infos, rng, seconds)
        c1 = [cpu_seconds(p) for p in pids]
        threads = [thread_cpu(p) for p in pids]
    finally:
        envs.close()
    return {"wall": wall, "steps": steps, "busy": [(b - a) / wall for a, b in zip(c0, c1)], "threads": threads}


def make(n: int, per_worker: int | None):
    """The 2-worker vector env of the diagnosis (geometric mode)."""
    return make_vector("geometric", n, per_worker)


def per_step_costs(n: int, seed: int = 3, number: int = 2000) -> dict:
    """Microseconds per step of the vector env's own work around one env's step."""
    with quiet_stdout():
        env = gym.make("DualRetrieval-v0", n_objects=n, motion="geometric")
    obs, info = env.reset(seed=seed)
    obs, reward, term, trunc, info = env.step(int(np.flatnonzero(info["action_mask"])[0]))
    shm = create_shared_memory(env.observation_space, n=2)
    reply = ((None, reward, term, trunc, info), True)  # what the worker pipes back
    blob = pickle.dumps(reply)
    merger = VectorEnv()
    merger.num_envs = 2

    def merge() -> None:
        infos: dict = {}
        for i in range(2):
            infos = merger._add_info(infos, info, i)

    def us(fn) -> float:
        return 1e6 * timeit.timeit(fn, number=number) / number

    out = {
        "reply bytes": len(blob),
        "scene bytes": len(pickle.dumps(info["scene"])),
        "worker: pickle reply (us)": us(lambda: pickle.dumps(reply)),
        "worker: of which the Scene (us)": us(lambda: pickle.dumps(info["scene"])),
        "worker: observation to shared memory (us)": us(
            lambda: write_to_shared_memory(env.observation_space, 0, obs, shm)
        ),
        "main: unpickle one reply (us)": us(lambda: pickle.loads(blob)),
        "main: merge two infos (us)": us(merge),
    }
    env.close()
    return out


class PoolReset(gym.Wrapper):
    """Resets from a fixed list of scenes, in turn (an explicit ``options["scene"]`` wins)."""

    def __init__(self, env: gym.Env, scenes: list[Scene], offset: int = 0) -> None:
        super().__init__(env)
        if not scenes:
            raise ValueError("PoolReset needs at least one scene")
        self.scenes, self.k = scenes, offset

    def reset(self, *, seed=None, options=None):
        if options and options.get("scene") is not None:
            return self.env.reset(seed=seed, options=options)
        scene, self.k = self.scenes[self.k % len(self.scenes)], self.k + 1
        return self.env.reset(seed=seed, options={**(options or {}), "scene": scene})


def _pool_single(n: int, scenes: list[Scene], seconds: float, seed: int) -> float:
    """Steps/s of one env resetting from ``scenes``."""
    with quiet_stdout():
        env = PoolReset(gym.make("DualRetrieval-v0", n_objects=n, motion="geometric"), scenes)
        _, info = env.reset(seed=seed)
    rng, steps, t0 = np.random.default_rng(seed), 0, time.perf_counter()
    try:
        while time.perf_counter() - t0 < seconds:
            _, _, term, trunc, info = env.step(int(rng.choice(np.flatnonzero(info["action_mask"]))))
            steps += 1
            if term or trunc:
                _, info = env.reset()
    finally:
        env.close()
    return steps / (time.perf_counter() - t0)


def _pool_vector(n: int, scenes: list[Scene], seconds: float, seed: int) -> float:
    """Steps/s (summed over workers) of a 2-worker async vector env resetting from ``scenes``."""
    with quiet_stdout():
        envs = gym.make_vec(
            "DualRetrieval-v0",
            num_envs=2,
            vectorization_mode="async",
            n_objects=n,
            motion="geometric",
            # Both workers walk the same pool (their actions, hence their episodes, differ).
            wrappers=[lambda e: PoolReset(e, scenes)],
        )
        _, infos = envs.reset(seed=seed)
    try:
        steps, wall = play_vector(envs, infos, np.random.default_rng(seed), seconds)
    finally:
        envs.close()
    return steps / wall


def pooled(n: int, seconds: float, reps: int = 2, pool: int = 200, seed: int = 0) -> dict:
    """Steps/s of one env and of the async vector env, both resetting from a pre-sampled pool."""
    scenes = [Scene.sample(n, np.random.default_rng(seed + k)) for k in range(pool)]
    memo.clear()  # neither side starts with the sampler's T-graphs (forked workers would inherit them)
    single, vector = [], []
    for rep in range(reps):
        single.append(_pool_single(n, scenes, seconds, seed + rep))
        vector.append(_pool_vector(n, scenes, seconds, seed + rep))
    return {"single": float(np.mean(single)), "vector": float(np.mean(vector))}


def _print_busy(n: int, seconds: float, per_worker: int | None) -> None:
    b = busy(n, seconds, per_worker=per_worker)
    what = "2-worker async" if per_worker is None else f"2-worker batched, {per_worker} per worker"
    print(f"{what}, N = {n}: {b['steps']} steps in {b['wall']:.1f} s, load {os.getloadavg()}")
    for name, frac, th in zip(("worker 0", "worker 1", "main"), b["busy"], b["threads"]):
        print(f"  {name}: busy {100 * frac:.0f} % of the wall time; threads' CPU s {th}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-objects", type=int, default=12)
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--pool", action="store_true", help="also: one env vs the vector env, resets from a pool")
    ap.add_argument(
        "--per-worker", type=int, nargs="*", default=[], metavar="K", help="also: the batched env, K per worker"
    )
    args = ap.parse_args(argv)
    if args.seconds <= 0:
        raise ValueError(f"--seconds must be positive, got {args.seconds}")
    for k in [None, *args.per_worker]:
        _print_busy(args.n_objects, args.seconds, k)
    for k, v in per_step_costs(args.n_objects).items():
        print(f"  {k}: {v:,.0f}")
    if args.pool:
        p = pooled(args.n_objects, args.seconds)
        print(
            f"resets from a pre-sampled pool, alternating, load {os.getloadavg()}: 1 env {p['single']:.0f} steps/s, "
            f"2-worker async {p['vector']:.0f} steps/s ({p['vector'] / p['single']:.2f}x)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
