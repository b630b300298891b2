"""Worker processes for batched vector envs: K envs per process, one reply per command.

:class:`WorkerPool` starts ``workers`` processes; each makes its block of envs (its own
pybullet DIRECT clients) into an :class:`~dual_retrieval_env.vector.env_batch.EnvBatch` and
serves ``step``, ``reset``, ``call``, ``set_attr`` and ``is_wrapped`` for all of them at once, so a
vector step costs one pipe round trip per worker, not per env. Every command gets
exactly one reply, a worker's error included, so the pipes never fall out of step.
Start methods are ``forkserver`` or ``spawn``: ``fork`` would copy the parent's
threads and pybullet clients into the workers.
"""

from __future__ import annotations

import multiprocessing
import os
import time
import traceback
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import CloudpickleWrapper, create_shared_memory, read_from_shared_memory

from dual_retrieval_env.vector.env_batch import READ_ONLY, EnvBatch
from dual_retrieval_env.world.checks import check_choice, check_int

#: Seconds without a command after which a worker prefetches more than one scene per env.
#: Between a learner's vector steps a worker waits only for its forward pass; a PPO
#: update is a far longer pause.
PAUSE = 0.02
#: Scenes a worker keeps prefetched in all, in a pause. The T-graph caches each
#: sampled geometry's tables (256 geometries, about one per sampled scene): a queue
#: much longer would see its scenes' tables evicted before their resets.
AHEAD = 64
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


def _worker(pipe, parent_pipe, block: range, fns: list, shm, space: gym.Space, modes: tuple) -> None:
    """A worker process: makes its envs, then serves commands until ``close``.

    Every command gets exactly one reply, ``(True, payload)`` or ``(False, (exception,
    traceback text))``, so the main process's pipes never fall out of step; observations
    go to the shared batch (rows ``block``), the rest through the pipe. While no command
    waits, the worker prefetches its envs' next scenes, one at a time
    (:meth:`EnvBatch.prefetch`): one per env between commands, and, once no command
    has come for :data:`PAUSE` seconds (the learner is updating, say), up to
    :data:`AHEAD` in all. Timing decides only when scenes are sampled, never which.
    """
    parent_pipe.close()
    batch = None
    try:
        views = read_from_shared_memory(space, shm, n=modes[3])
        batch = EnvBatch([fn() for fn in fns], *modes[:3])
        ahead = max(1, AHEAD // len(fns))
        pipe.send((True, None))
        handlers = {
            "step": batch.step,
            "reset": batch.reset,
            "call": batch.call,
            "set_attr": batch.set_attr,
            "is_wrapped": batch.is_wrapped,
        }
        replied = time.perf_counter()
        while True:
            _prefetch_until_asked(pipe, batch, replied, ahead)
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
            replied = time.perf_counter()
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


def _prefetch_until_asked(pipe, batch: EnvBatch, replied: float, ahead: int) -> None:
    """Prefetch scenes until a command waits or none is left to sample: one per env at
    first, up to ``ahead`` per env once no command has come for :data:`PAUSE` seconds
    since the last reply (at ``replied``)."""
    while not pipe.poll():
        waited = time.perf_counter() - replied
        paused = waited >= PAUSE
        if batch.prefetch(ahead if paused else 1):
            continue  # idle time used; look at the pipe again
        if paused:
            return  # every queue is full: wait for the command
        pipe.poll(PAUSE - waited)


def _send_error(pipe, error: Exception) -> None:
    """Reply with ``error`` and its traceback (a ``RuntimeError`` naming it when it does not pickle)."""
    trace = traceback.format_exc()
    try:
        pipe.send((False, (error, trace)))
    except Exception:
        pipe.send((False, (RuntimeError(repr(error)), trace)))


class WorkerPool:
    """Worker processes holding consecutive blocks of envs: one command to each, one reply from each.

    The transport of :class:`~dual_retrieval_env.vector.vector_env.BatchedVectorEnv` and of
    agents' SB3 adapter (``agents.batched``): observations land in :attr:`observations`
    (numpy views of one shared-memory batch), everything else comes back through the
    pipes. Commands are :class:`~dual_retrieval_env.vector.env_batch.EnvBatch`'s.

    Args:
        env_fns: one factory per env, called in its worker (cloudpickled, so closures work).
        workers: worker processes (:func:`split`).
        space: one env's observation space.
        context: ``"forkserver"`` or ``"spawn"``.
        autoreset_mode: the workers' autoreset.
        prefetch: whether the workers prefetch scenes while they wait.
        trusted: wrapper types that pass resets through (:func:`~dual_retrieval_env.vector.env_batch.resets_through`).

    Raises:
        ValueError: bad ``workers`` or ``context``; whatever a worker raised making its envs.
    """

    def __init__(
        self,
        env_fns: Sequence[Callable[[], gym.Env]],
        workers: int | None,
        space: gym.Space,
        context: str = "forkserver",
        autoreset_mode: AutoresetMode = AutoresetMode.NEXT_STEP,
        prefetch: bool = True,
        trusted: Sequence[type] = (),
    ) -> None:
        self.blocks = split(len(env_fns), workers)
        check_choice("context", context, CONTEXTS)
        self.workers, self.closed = len(self.blocks), False
        ctx = multiprocessing.get_context(context)
        shm = create_shared_memory(space, n=len(env_fns), ctx=ctx)
        self.observations = read_from_shared_memory(space, shm, n=len(env_fns))
        self.pipes, self.processes = [], []
        # Each env's mask as its last reset or step reported it (info["action_mask"]):
        # None where unknown, or where a call may have changed the env since (masks()).
        self._masks: list[Any] = [None] * len(env_fns)
        for w, block in enumerate(self.blocks):
            parent, child = ctx.Pipe()
            fns = [CloudpickleWrapper(env_fns[i]) for i in block]
            args = (child, parent, block, fns, shm, space, (autoreset_mode, prefetch, tuple(trusted), len(env_fns)))
            proc = ctx.Process(target=_worker, name=f"WorkerPool-{w}", args=args, daemon=True)
            proc.start()
            child.close()
            self.pipes.append(parent)
            self.processes.append(proc)
        try:
            self._gather()  # every worker has made its envs (or the first failure is raised)
        except BaseException:
            self.close(terminate=True)
            raise

    def cut(self, values: Sequence[Any]) -> list[list[Any]]:
        """``values`` (one per env) cut into the workers' blocks."""
        return [[values[i] for i in block] for block in self.blocks]

    def request(self, command: str, per_worker: Sequence[tuple]) -> list[Any]:
        """Send ``command`` with ``per_worker[w]`` to worker w; the replies, flattened to one per env.

        Raises:
            ClosedEnvironmentError: after :meth:`close`.
            Exception: the first worker's error, once every worker has replied.
        """
        if self.closed:
            raise gym.error.ClosedEnvironmentError("the worker pool is closed")
        for pipe, data in zip(self.pipes, per_worker):
            pipe.send((command, data))
        replies = self._gather()
        out = None if command == "set_attr" else [r for reply in replies for r in reply]
        self._remember_masks(command, per_worker, out)
        return out

    def _remember_masks(self, command: str, per_worker: Sequence[tuple], out: list | None) -> None:
        """Keep the masks a ``step`` or ``reset`` reported; forget them all after a command
        that may change an env (``set_attr``, a ``call`` outside :data:`READ_ONLY`)."""
        if command == "step":  # (reward, terminated, truncated, info); after an autoreset, the reset's info
            self._masks = [r[3].get("action_mask") for r in out]
        elif command == "reset":  # (info,) per env, for the envs of each worker's mask
            chosen = [on for data in per_worker for on in data[2]]
            for i, ((info,), on) in enumerate(zip(out, chosen)):
                if on:
                    self._masks[i] = info.get("action_mask")
        elif command == "set_attr" or (command == "call" and per_worker[0][0] not in READ_ONLY):
            self._masks = [None] * len(self._masks)

    def masks(self, indices: Sequence[int]) -> list[Any] | None:
        """The action masks of envs ``indices`` as their last reset or step reported them
        (``info["action_mask"]``, which is ``action_masks()`` of that state; no round
        trip), or None when any of them is unknown (ask the envs instead)."""
        chosen = [self._masks[i] for i in indices]
        return None if any(m is None for m in chosen) else [m.copy() for m in chosen]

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
                f"worker {w} of the worker pool exited (exit code {self.processes[w].exitcode}) before replying; "
                "its traceback is on stderr (with forkserver or spawn, a script must create vector envs under "
                "`if __name__ == '__main__':`)"
            ) from None

    def close(self, terminate: bool = False, timeout: float = 30.0) -> None:
        """Stop the workers (they close their envs); ``terminate`` kills them instead. Safe twice."""
        if self.closed:
            return
        self.closed = True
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
