"""A batched async vector env: W worker processes, each stepping K = num_envs / W envs.

Gymnasium's :class:`~gymnasium.vector.AsyncVectorEnv` runs one env per process in
lockstep: a vector step lasts as long as its slowest env, and in geometric mode a step
costs ~2 ms of CPU while a reset (sampling a scene) costs ~18 ms, so a worker that
resets holds the others idle (measured: two workers gave 0.96x the throughput of one env).
:class:`BatchedVectorEnv` gives each worker K envs and one command per vector step:
the worker steps its K envs one after the other and sends one reply. A worker's
share of a vector step is then a sum of K step costs, whose spread relative to its
mean shrinks as K grows, and the pipe round trip is paid once per K env steps. While
no command waits, a worker samples its envs' next scenes (the scene prefetch of
:mod:`dual_retrieval_env.vector.env_batch`), so resets cost little inside the lockstep.
The processes, pipes and shared observations are :class:`~dual_retrieval_env.vector.pool.WorkerPool`'s.

Reached the Gymnasium way (the registration's ``vector_entry_point``)::

    envs = gym.make_vec("DualRetrieval-v0", num_envs=8, vectorization_mode="vector_entry_point", workers=2)

Gymnasium 1.4's ``make_vec`` refuses ``vector_kwargs`` in ``vector_entry_point`` mode
and passes every keyword to the entry point, so ``workers`` (and ``context``,
``autoreset_mode``, ``copy``, ``prefetch``) are keywords of the call; the others go to
each env. A script must create the env under ``if __name__ == "__main__":`` (the
workers start by ``forkserver`` or ``spawn``).

Semantics are Gymnasium's vector envs': ``reset(seed=s)`` seeds env ``i`` with
``s + i`` (or a list, or ``None``), ``options["reset_mask"]`` resets a subset,
autoreset is ``NEXT_STEP`` by default (``SAME_STEP`` and ``DISABLED`` too), infos are
merged with :meth:`VectorEnv._add_info` in env order, and the observations of every
env live in one shared-memory batch. So the same seeds and actions give the same
per-env episodes as ``vectorization_mode="sync"`` with the same ``num_envs``.
"""

from __future__ import annotations

import functools
from copy import deepcopy
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space, iterate

from dual_retrieval_env.vector.env_batch import make_env
from dual_retrieval_env.vector.pool import CONTEXTS, WorkerPool, split
from dual_retrieval_env.world.checks import check_choice

__all__ = ["BatchedVectorEnv", "split"]


class BatchedVectorEnv(VectorEnv):
    """``num_envs`` envs in ``workers`` processes, ``num_envs / workers`` per process.

    The ``vector_entry_point`` of ``DualRetrieval-v0``; see the module docstring.

    Args:
        num_envs: envs in all (a multiple of ``workers``).
        workers: worker processes (each holds ``num_envs / workers`` envs, each env its
            own pybullet DIRECT client); ``None``: the largest divisor of ``num_envs``
            that is at most the CPU count.
        context: the multiprocessing start method, ``"forkserver"`` (default) or
            ``"spawn"``; ``fork`` would copy the parent's threads and clients.
        autoreset_mode: Gymnasium's ``AutoresetMode`` (``NEXT_STEP`` by default, as
            ``AsyncVectorEnv``).
        copy: ``reset`` and ``step`` return a copy of the shared observation batch.
        prefetch: workers sample their envs' next scenes while they wait (the same
            episodes; :mod:`dual_retrieval_env.vector.env_batch`).
        env_id: the registered id each worker makes.
        max_episode_steps: the ``TimeLimit`` (``make_vec`` passes the registration's).
        **env_kwargs: the env's own arguments (``n_objects``, ``motion``, ...).

    Raises:
        ValueError: bad ``num_envs``, ``workers``, ``context`` or ``autoreset_mode``.
    """

    def __init__(
        self,
        num_envs: int = 2,
        workers: int | None = None,
        context: str = "forkserver",
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        copy: bool = True,
        prefetch: bool = True,
        env_id: str = "DualRetrieval-v0",
        max_episode_steps: int | None = None,
        **env_kwargs: Any,
    ) -> None:
        split(num_envs, workers)  # bad num_envs / workers fail before any env is made
        check_choice("context", context, CONTEXTS)
        modes = [m.value for m in AutoresetMode]
        check_choice("autoreset_mode", getattr(autoreset_mode, "value", autoreset_mode), modes)
        self.num_envs, self.copy = num_envs, copy
        self.autoreset_mode = AutoresetMode(autoreset_mode)
        factory = functools.partial(make_env, env_id, max_episode_steps, env_kwargs)
        # Spaces and metadata from an env made here: the env connects no pybullet client before its first reset.
        probe = factory()
        self.metadata = {**probe.metadata, "autoreset_mode": self.autoreset_mode}
        self.render_mode = probe.render_mode
        self.single_action_space, self.single_observation_space = probe.action_space, probe.observation_space
        probe.close()
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.pool = WorkerPool(
            [factory] * num_envs, workers, self.single_observation_space, context, self.autoreset_mode, prefetch
        )
        self.workers, self.processes = self.pool.workers, self.pool.processes

    def _obs(self):
        shared = self.pool.observations
        return deepcopy(shared) if self.copy else shared

    # -- the VectorEnv API ------------------------------------------------------------
    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        """Reset every env (or those of ``options["reset_mask"]``); env ``i`` gets ``seed + i``."""
        seeds = [None] * self.num_envs if seed is None else seed
        if isinstance(seeds, int):
            seeds = [seeds + i for i in range(self.num_envs)]
        if len(seeds) != self.num_envs:
            raise ValueError(f"seed must be None, an int or {self.num_envs} seeds, got {len(seeds)}")
        mask = np.ones(self.num_envs, dtype=np.bool_)
        if options is not None and "reset_mask" in options:
            options = dict(options)
            mask = options.pop("reset_mask")
            if not (isinstance(mask, np.ndarray) and mask.dtype == np.bool_ and mask.shape == (self.num_envs,)):
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({self.num_envs},)")
            if not mask.any():
                raise ValueError("options['reset_mask'] resets no env")
        per_worker = [(s, options, m) for s, m in zip(self.pool.cut(list(seeds)), self.pool.cut(list(mask)))]
        infos: dict[str, Any] = {}
        for i, (info,) in enumerate(self.pool.request("reset", per_worker)):
            infos = self._add_info(infos, info, i)
        return self._obs(), infos

    def step(self, actions):
        """Step every env (an ended episode's env resets instead, ``NEXT_STEP``)."""
        results = self.pool.request("step", [(a,) for a in self.pool.cut(list(iterate(self.action_space, actions)))])
        infos: dict[str, Any] = {}
        for i, (_, _, _, info) in enumerate(results):
            infos = self._add_info(infos, info, i)
        rewards, terms, truncs = (np.array([r[k] for r in results], dtype=t) for k, t in enumerate((float, bool, bool)))
        return self._obs(), rewards, terms, truncs, infos

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """Each env's ``name``, called with the arguments when it is a method (one round trip)."""
        return tuple(self.pool.request("call", [(name, args, kwargs)] * self.workers))

    def get_attr(self, name: str) -> tuple[Any, ...]:
        """Each env's attribute ``name``."""
        return self.call(name)

    def set_attr(self, name: str, values: Any) -> None:
        """Set ``name`` on every env: ``values[i]`` on env ``i`` (a list or tuple), else ``values`` on all."""
        if not isinstance(values, (list, tuple)):
            values = [values] * self.num_envs
        if len(values) != self.num_envs:
            raise ValueError(f"set_attr needs {self.num_envs} values, got {len(values)}")
        self.pool.request("set_attr", [(name, v) for v in self.pool.cut(list(values))])

    def action_masks(self) -> np.ndarray:
        """``(num_envs, n)`` bool: each env's ``action_masks()`` (sb3-contrib's ``MaskablePPO`` asks for it).

        The masks its last reset or step reported (``info["action_mask"]``, which is
        ``action_masks()`` of that state): no round trip to the workers. After a call
        that may have changed an env, the envs are asked.
        """
        masks = self.pool.masks(range(self.num_envs))  # (WorkerPool.masks)
        return np.stack(self.call("action_masks") if masks is None else masks)

    def render(self) -> tuple[Any, ...]:
        """Each env's frame."""
        return self.call("render")

    @property
    def np_random_seed(self) -> tuple[int, ...]:
        """Each env's seed (as Gymnasium's vector envs)."""
        return self.get_attr("np_random_seed")

    @property
    def np_random(self) -> tuple[np.random.Generator, ...]:
        """Copies of each env's generator (they live in the workers)."""
        return self.get_attr("np_random")

    def close_extras(self, terminate: bool = False, timeout: float = 30.0) -> None:
        """Stop the workers (they close their envs); ``terminate`` kills them instead."""
        if hasattr(self, "pool"):
            self.pool.close(terminate, timeout)
