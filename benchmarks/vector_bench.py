"""The vector rows of the throughput table: Gymnasium's async vector env and the batched one.

* ``per_worker=None``: ``gym.make_vec(..., num_envs=2, vectorization_mode="async")``, one
  env per worker process (Gymnasium's ``AsyncVectorEnv``);
* ``per_worker=K``: ``gym.make_vec(..., num_envs=2 * K, vectorization_mode="vector_entry_point",
  workers=2)``, :class:`dual_retrieval_env.vector.vector_env.BatchedVectorEnv` with K envs per worker
  (``prefetch=False``: without its scene prefetch).

Masks from ``infos["action_mask"]`` of the last step (``masks="info"``: one round trip
per vector step) or asked before every step (``masks="call"``: a second round trip, as
sb3-contrib's MaskablePPO asks ``env_method("action_masks")``; the batched env's
``action_masks()``, Gymnasium's ``np.stack(envs.call("action_masks"))``). Random legal
actions, resets included; steps are summed over envs, and an env's autoreset step (its
mask is empty, any action goes) is not counted, though its reset is in the wall time.
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np

from benchmarks.common import quiet_stdout, random_legal, vector_masks

#: Envs per worker of the batched rows (2 workers each).
PER_WORKER = (1, 2, 4, 8)
#: The K of the row without scene prefetch (``BatchedVectorEnv(prefetch=False)``).
NO_PREFETCH = 4


def make(motion: str, n: int, per_worker: int | None, prefetch: bool = True):
    """Gymnasium's 2-worker async vector env (``per_worker=None``) or the batched one, K envs per worker."""
    if per_worker is None:
        return gym.make_vec("DualRetrieval-v0", num_envs=2, vectorization_mode="async", n_objects=n, motion=motion)
    return gym.make_vec(
        "DualRetrieval-v0",
        num_envs=2 * per_worker,
        vectorization_mode="vector_entry_point",
        workers=2,
        prefetch=prefetch,
        n_objects=n,
        motion=motion,
    )


def vector(
    motion: str,
    n: int,
    min_episodes: int,
    min_seconds: float,
    cap_seconds: float,
    seed: int = 0,
    masks: str = "info",
    per_worker: int | None = None,
    prefetch: bool = True,
) -> dict:
    """Steps/s and episodes/s of a 2-worker vector env (steps summed over its envs).

    Runs until ``min_episodes`` episodes and ``min_seconds`` have passed, or ``cap_seconds``.
    """
    if masks not in ("info", "call"):
        raise ValueError(f"masks must be 'info' or 'call', got {masks!r}")
    with quiet_stdout():
        envs = make(motion, n, per_worker, prefetch)
        _, infos = envs.reset(seed=seed)
    ask = getattr(envs, "action_masks", None) or (lambda: np.stack(envs.call("action_masks")))
    rng = np.random.default_rng(seed)
    steps = episodes = 0
    t0 = time.perf_counter()
    try:
        while True:
            mask = ask() if masks == "call" else vector_masks(infos)
            live = mask.any(axis=1)  # an empty mask: this env's next step is an autoreset
            _, _, term, trunc, infos = envs.step(random_legal(mask, rng))
            steps += int(live.sum())
            episodes += int(np.sum((term | trunc) & live))
            dt = time.perf_counter() - t0
            if (episodes >= min_episodes and dt >= min_seconds) or dt >= cap_seconds:
                break
    finally:
        envs.close()
    return {"steps": steps, "episodes": episodes, "seconds": dt}


def kinds(per_worker=PER_WORKER) -> list[tuple]:
    """(row label, measurement) of every vector row of the throughput table."""
    out = [
        ("2-worker async, infos masks", vector),
        ("2-worker async, call masks", lambda *a: vector(*a, masks="call")),
    ]
    for k in per_worker:
        for masks, what in (("info", "infos masks"), ("call", "action_masks()")):
            out.append((f"2-worker batched, {k} per worker, {what}", _batched(k, masks)))
    if NO_PREFETCH in per_worker:  # what the scene prefetch adds
        out.append(
            (
                f"2-worker batched, {NO_PREFETCH} per worker, infos masks, no prefetch",
                _batched(NO_PREFETCH, "info", False),
            )
        )
    return out


def _batched(k: int, masks: str, prefetch: bool = True):
    return lambda *a: vector(*a, masks=masks, per_worker=k, prefetch=prefetch)
