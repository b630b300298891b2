"""A batched async vector env: W worker processes, each stepping K = num_envs / W envs.

Gymnasium's :class:`~gymnasium.vector.AsyncVectorEnv` runs one env per process in
lockstep: a vector step lasts as long as its slowest env, and in tgraph mode a step
costs ~2 ms of CPU while a reset (sampling a scene) costs ~18 ms, so a worker that
resets holds the others idle (issue 12: 0.96x one env with two workers).
:class:`BatchedVectorEnv` gives each worker K envs and one command per vector step:
the worker steps its K envs one after the other and sends one reply. A worker's
share of a vector step is then a sum of K step costs, whose spread relative to its
mean shrinks as K grows, and the pipe round trip is paid once per K env steps.

Reached the Gymnasium way (the registration's ``vector_entry_point``)::

    envs = gym.make_vec("DualRetrieval-v0", num_envs=8, vectorization_mode="vector_entry_point", workers=2)

Gymnasium 1.4's ``make_vec`` refuses ``vector_kwargs`` in ``vector_entry_point`` mode
and passes every keyword to the entry point, so ``workers`` (and ``context``,
``autoreset_mode``, ``copy``) are keywords of the call; the others go to each env.

Semantics are Gymnasium's vector envs': ``reset(seed=s)`` seeds env ``i`` with
``s + i`` (or a list, or ``None``), ``options["reset_mask"]`` resets a subset,
autoreset is ``NEXT_STEP`` by default (``SAME_STEP`` and ``DISABLED`` too), infos are
merged with :meth:`VectorEnv._add_info` in env order, and the observations of every
env live in one shared-memory batch. So the same seeds and actions give the same
per-env episodes as ``vectorization_mode="sync"`` with the same ``num_envs``.
"""

from __future__ import annotations

import multiprocessing
import os
import traceback
from collections.abc import Sequence
from copy import deepcopy
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space, create_shared_memory, iterate, read_from_shared_memory

from dual_retrieval_env.checks import check_choice, check_int
from dual_retrieval_env.env_batch import EnvBatch, make_env

#: Start methods that do not copy the parent's state (threads, pybullet clients) into a worker.
CONTEXTS = ("forkserver", "spawn")


def split(num_envs: int, workers: int | None = None) -> list[range]:
    """The env indices each worker holds: ``workers`` consecutive blocks of ``num_envs / workers``.

    ``workers=None``: the largest divisor of ``num_envs`` that is at most the CPU count.

    Raises:
        ValueError: when an argument is not a positive integer or ``workers`` does not divide ``num_envs``.
    """
    check_int("num_envs", num_envs, 1)
    if workers is None:
        workers = max(w for w in range(1, min(num_envs, os.cpu_count() or 1) + 1) if num_envs % w == 0)
    check_int("workers", workers, 1)
    if num_envs % workers:
        raise ValueError(f"num_envs ({num_envs}) must be a multiple of workers ({workers})")
    k = num_envs // workers
    return [range(w * k, (w + 1) * k) for w in range(workers)]


def _write(view: Any, i: int, value: Any) -> None:
    """Write one env's observation into row ``i`` of the shared batch (numpy views made once)."""
    if isinstance(view, dict):
        for key, v in view.items():
            _write(v, i, value[key])
    elif isinstance(view, tuple):
        for v, x in zip(view, value):
            _write(v, i, x)
    else:
        view[i] = value


def _worker(pipe, parent_pipe, block: range, spec: tuple, shm, space: gym.Space, modes: tuple) -> None:
    """A worker process: makes its envs, then serves commands until ``close``.

    Every command gets exactly one reply, ``(True, payload)`` or ``(False, (exception,
    traceback text))``, so the main process's pipes never fall out of step; observations
    go to the shared batch (rows ``block``), the rest through the pipe. While no command
    waits, the worker prefetches its envs' next scenes, one at a time
    (:meth:`EnvBatch.prefetch`).
    """
    parent_pipe.close()
    views = read_from_shared_memory(space, shm, n=spec[3])
    batch = None
    try:
        batch = EnvBatch([make_env(*spec[:3]) for _ in block], *modes)
        pipe.send((True, None))
        handlers = {"step": batch.step, "reset": batch.reset, "call": batch.call, "set_attr": batch.set_attr}
        while True:
            if not pipe.poll() and batch.prefetch():
                continue  # idle time used; look at the pipe again
            command, data = pipe.recv()
            if command == "close":
                break
            try:
                payload = handlers[command](*data)
                if command in ("step", "reset"):  # observations to the shared batch, the rest to the pipe
                    for j, r in zip(block, payload):
                        if r[0] is not None:
                            _write(views, j, r[0])
                    payload = [r[1:] for r in payload]
                pipe.send((True, payload))
            except Exception as e:  # the main process re-raises it
                _send_error(pipe, e)
    except Exception as e:  # env construction failed
        _send_error(pipe, e)
    except KeyboardInterrupt:
        pass
    finally:
        if batch is not None:
            batch.close()
        try:
            pipe.send((True, None))  # close's acknowledgement
        except OSError:
            pass  # the main process has gone
        pipe.close()


def _send_error(pipe, error: Exception) -> None:
    """Reply with ``error`` and its traceback (a ``RuntimeError`` naming it when it does not pickle)."""
    trace = traceback.format_exc()
    try:
        pipe.send((False, (error, trace)))
    except Exception:
        pipe.send((False, (RuntimeError(repr(error)), trace)))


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
            episodes; :mod:`dual_retrieval_env.env_batch`).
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
        self.blocks = split(num_envs, workers)
        check_choice("context", context, CONTEXTS)
        modes = [m.value for m in AutoresetMode]
        check_choice("autoreset_mode", getattr(autoreset_mode, "value", autoreset_mode), modes)
        self.num_envs, self.workers, self.copy = num_envs, len(self.blocks), copy
        self.autoreset_mode = AutoresetMode(autoreset_mode)
        spec = (env_id, max_episode_steps, env_kwargs, num_envs)
        # Spaces and metadata from an env made here: the env connects no pybullet client before its first reset.
        probe = make_env(*spec[:3])
        self.metadata = {**probe.metadata, "autoreset_mode": self.autoreset_mode}
        self.render_mode = probe.render_mode
        self.single_action_space, self.single_observation_space = probe.action_space, probe.observation_space
        probe.close()
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        ctx = multiprocessing.get_context(context)
        shm = create_shared_memory(self.single_observation_space, n=num_envs, ctx=ctx)
        self.observations = read_from_shared_memory(self.single_observation_space, shm, n=num_envs)
        self.pipes, self.processes = [], []
        for w, block in enumerate(self.blocks):
            parent, child = ctx.Pipe()
            modes = (self.autoreset_mode, prefetch)
            args = (child, parent, block, spec, shm, self.single_observation_space, modes)
            proc = ctx.Process(target=_worker, name=f"BatchedVectorEnv-{w}", args=args, daemon=True)
            proc.start()
            child.close()
            self.pipes.append(parent)
            self.processes.append(proc)
        try:
            self._gather()  # every worker has made its envs (or the first failure is raised)
        except BaseException:
            self.close(terminate=True)
            raise

    # -- the protocol: one command to every worker, one reply from each ---------------
    def _send(self, command: str, per_worker: Sequence[Any]) -> None:
        if self.closed:
            raise gym.error.ClosedEnvironmentError("the BatchedVectorEnv is closed")
        for pipe, data in zip(self.pipes, per_worker):
            pipe.send((command, data))

    def _gather(self) -> list[Any]:
        """Every worker's reply; the first worker error is raised once all have replied."""
        replies = [self._recv(w) for w in range(self.workers)]
        for w, (ok, payload) in enumerate(replies):
            if not ok:
                error, trace = payload
                if hasattr(error, "add_note"):  # Python >= 3.11
                    error.add_note(f"in worker {w} of {self.workers}:\n{trace}")
                raise error
        return [payload for _, payload in replies]

    def _recv(self, w: int) -> tuple[bool, Any]:
        try:
            return self.pipes[w].recv()
        except (EOFError, OSError):
            self.processes[w].join(5)
            raise RuntimeError(
                f"worker {w} of the BatchedVectorEnv exited (exit code {self.processes[w].exitcode}); with "
                "forkserver or spawn a script must create vector envs under `if __name__ == '__main__':`"
            ) from None

    def _flat(self, replies: list[list[Any]]) -> list[Any]:
        return [r for reply in replies for r in reply]

    def _batch(self, values: Sequence[Any]) -> list[list[Any]]:
        """``values`` (one per env) cut into the workers' blocks."""
        return [[values[i] for i in block] for block in self.blocks]

    def _obs(self):
        return deepcopy(self.observations) if self.copy else self.observations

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
        per_worker = [(s, options, m) for s, m in zip(self._batch(list(seeds)), self._batch(list(mask)))]
        self._send("reset", per_worker)
        infos: dict[str, Any] = {}
        for i, (info,) in enumerate(self._flat(self._gather())):
            infos = self._add_info(infos, info, i)
        return self._obs(), infos

    def step(self, actions):
        """Step every env (an ended episode's env resets instead, ``NEXT_STEP``)."""
        self._send("step", [(a,) for a in self._batch(list(iterate(self.action_space, actions)))])
        results = self._flat(self._gather())
        infos: dict[str, Any] = {}
        for i, (_, _, _, info) in enumerate(results):
            infos = self._add_info(infos, info, i)
        rewards, terms, truncs = (np.array([r[k] for r in results], dtype=t) for k, t in enumerate((float, bool, bool)))
        return self._obs(), rewards, terms, truncs, infos

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """Each env's ``name``, called with the arguments when it is a method (one round trip)."""
        self._send("call", [(name, args, kwargs)] * self.workers)
        return tuple(self._flat(self._gather()))

    def get_attr(self, name: str) -> tuple[Any, ...]:
        """Each env's attribute ``name``."""
        return self.call(name)

    def set_attr(self, name: str, values: Any) -> None:
        """Set ``name`` on every env: ``values[i]`` on env ``i`` (a list or tuple), else ``values`` on all."""
        if not isinstance(values, (list, tuple)):
            values = [values] * self.num_envs
        if len(values) != self.num_envs:
            raise ValueError(f"set_attr needs {self.num_envs} values, got {len(values)}")
        self._send("set_attr", [(name, v) for v in self._batch(list(values))])
        self._gather()

    def action_masks(self) -> np.ndarray:
        """``(num_envs, n)`` bool: each env's ``action_masks()`` (sb3-contrib's ``MaskablePPO`` asks for it)."""
        return np.stack(self.call("action_masks"))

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
        for pipe, proc in zip(self.pipes, self.processes):
            if not terminate and proc.is_alive():
                try:
                    pipe.send(("close", None))
                    if pipe.poll(timeout):
                        pipe.recv()
                except (BrokenPipeError, EOFError, OSError):
                    pass  # the worker has gone already
            pipe.close()
        for proc in self.processes:
            proc.join(0 if terminate else timeout)
            if proc.is_alive():
                proc.terminate()
                proc.join()

    def __del__(self) -> None:
        if not getattr(self, "closed", True) and hasattr(self, "processes"):
            self.close(terminate=True)
