"""K envs stepped in turn with a vector env's autoreset: the core of a batched vector env's worker.

In-process and pipe-free (:mod:`dual_retrieval_env.vector.vector_env` runs one :class:`EnvBatch`
per worker process; tests run it directly). Results come back per env, in env order,
exactly as each env returned them.

**Scene prefetch.** In geometric mode a reset costs several steps of CPU, most of it
sampling the scene (:meth:`DualRetrievalEnv.sample_scene`). A lockstep worker that
resets holds the others back, while a worker that has replied waits for them with
nothing to do. :meth:`EnvBatch.prefetch` uses that wait: it samples the scene an env's
next unseeded reset would sample, from the env's own ``np_random``, and keeps it with
the generator's state from before the draw and the env's
:meth:`~DualRetrievalEnv.sample_settings`. The reset then starts from that scene
(``options={"scene": ...}``, the same episode). A draw runs in the sampler's stages
(:meth:`~DualRetrievalEnv.sample_scene_stages`, each a small part of a draw), so
a worker answers a command between two stages instead of after a whole draw; a reset
of the env being drawn for finishes the draw first. Asked for more than one scene per env
(``depth``; a worker asks in a long pause, such as a learner's update), it samples the
scenes of the resets after that one too: each from the generator state the previous
draw left, which is where the env's own resets would draw them, since a step draws
nothing. A reset whose settings are no longer those of its scene (a curriculum has
changed ``n_objects``) restores the generator to that scene's state, drops the
queue and samples. Whatever else could see or move the generator first restores the
state of the oldest queued scene and drops the queue: a seeded reset, ``set_attr``,
and any ``call`` but the read-only ones of :data:`READ_ONLY`. So prefetching changes
when the work is done, never what the envs do.
"""

from __future__ import annotations

from collections.abc import Generator, Sequence
from typing import Any

import gymnasium as gym
from gymnasium.vector import AutoresetMode
from gymnasium.wrappers import OrderEnforcing, PassiveEnvChecker, TimeLimit

#: Env methods a vector env has its own methods for, refused by :meth:`EnvBatch.call`.
RESERVED = ("reset", "step", "close", "set_wrapper_attr")
#: Calls that neither read nor draw from an env's generator: they keep a prefetched scene.
READ_ONLY = frozenset({"action_masks", "encode", "decode", "metrics", "render", "schedule", "spec"})
#: Wrappers whose ``reset`` passes seed and options through unchanged (``gym.make``'s own).
PASS_THROUGH: tuple[type, ...] = (TimeLimit, OrderEnforcing, PassiveEnvChecker)


def resets_through(env: gym.Env, trusted: Sequence[type] = ()) -> bool:
    """Whether ``env.reset()`` is its unwrapped env's reset: no wrapper in between changes it.

    A wrapper that does not override ``reset``, or is exactly one of :data:`PASS_THROUGH`
    or ``trusted``, passes; any other (one that seeds its resets, say) does not, and
    prefetching a scene for it would start another episode than its reset would.
    """
    known = PASS_THROUGH + tuple(trusted)
    while isinstance(env, gym.Wrapper):
        if type(env).reset is not gym.Wrapper.reset and type(env) not in known:
            return False
        env = env.env
    return True


def make_env(env_id: str, max_episode_steps: int | None, env_kwargs: dict) -> gym.Env:
    """One env as ``gym.make_vec(..., vectorization_mode="sync")`` makes it (the same wrappers)."""
    if max_episode_steps is not None:
        env_kwargs = {**env_kwargs, "max_episode_steps": max_episode_steps}
    return gym.make(env_id, **env_kwargs)


class EnvBatch:
    """K envs stepped one after the other, with a vector env's autoreset.

    Args:
        envs: the envs (already made).
        autoreset_mode: what ``step`` does after an episode ends (Gymnasium's modes).
        prefetch: whether :meth:`prefetch` samples next scenes (never for an env
            without ``unwrapped.sample_scene`` or whose wrappers change its reset,
            :func:`resets_through`).
        trusted: wrapper types known to pass resets through (e.g. SB3's ``Monitor``).
    """

    def __init__(
        self,
        envs: Sequence[gym.Env],
        autoreset_mode: AutoresetMode = AutoresetMode.NEXT_STEP,
        prefetch: bool = True,
        trusted: Sequence[type] = (),
    ) -> None:
        self.envs = list(envs)
        self.mode = AutoresetMode(autoreset_mode)
        self.autoreset = [False] * len(self.envs)
        self.started = [False] * len(self.envs)  # np_random exists once an env has been reset
        # Env j's queue of prefetched (scene or the sampler's error, generator state
        # before the draw, the env's sample settings then), oldest first.
        self.pending: list[list[tuple[Any, dict, tuple]]] = [[] for _ in self.envs]
        # The draw under way, in stages: (env, its sampler's stages, state, settings), or None.
        self.drawing: tuple[int, Generator, dict, tuple] | None = None
        self.can_prefetch = [
            prefetch and hasattr(env.unwrapped, "sample_scene_stages") and resets_through(env, trusted)
            for env in self.envs
        ]

    # -- prefetching ------------------------------------------------------------------
    def prefetch(self, depth: int = 1) -> bool:
        """Take the prefetch one stage further (a small part of a draw); False when
        every queue holds ``depth`` scenes and no draw is under way.

        A draw starts for the env with the shortest queue below ``depth`` (the first
        such) and runs in the sampler's stages
        (:meth:`~dual_retrieval_env.env.DualRetrievalEnv.sample_scene_stages`), so a
        worker can answer a command between two stages; its scene joins the queue at
        its last stage.

        Raises:
            ValueError: when ``depth`` is below 1.
        """
        if depth < 1:
            raise ValueError(f"prefetch depth must be at least 1, got {depth}")
        if self.drawing is None:
            best = None
            for j in range(len(self.envs)):
                if self.started[j] and self.can_prefetch[j] and len(self.pending[j]) < depth:
                    if best is None or len(self.pending[j]) < len(self.pending[best]):
                        best = j
            if best is None:
                return False
            env = self.envs[best].unwrapped
            state, settings = env.np_random.bit_generator.state, env.sample_settings()
            self.drawing = (best, env.sample_scene_stages(), state, settings)
        self._draw()
        return True

    def _draw(self, to_end: bool = False) -> None:
        """One stage of the draw under way (all of them with ``to_end``); a finished draw joins its env's queue."""
        j, stages, state, settings = self.drawing
        try:
            while True:
                next(stages)
                if not to_end:
                    return
        except StopIteration as done:
            scene = done.value[0]
        except ValueError as e:  # the reset raises it, as the env would have
            scene = e
        self.drawing = None
        self.pending[j].append((scene, state, settings))

    def forget(self, j: int | None = None) -> None:
        """Drop env ``j``'s prefetched scenes (every env's with None), restoring its generator."""
        for i in range(len(self.envs)) if j is None else [j]:
            drawing = self.drawing is not None and self.drawing[0] == i
            if self.pending[i] or drawing:
                first = self.pending[i][0][1] if self.pending[i] else self.drawing[2]
                self.envs[i].unwrapped.np_random.bit_generator.state = first
                self.pending[i] = []
            if drawing:
                self.drawing = None

    def _reset(self, j: int, seed: int | None = None, options: dict | None = None) -> tuple:
        """Env ``j``'s reset, from its oldest prefetched scene when the reset would sample that scene."""
        self.autoreset[j], self.started[j] = False, True
        if self.drawing is not None and self.drawing[0] == j:
            if seed is not None:
                self.drawing = None  # the reseed replaces the generator
            else:
                self._draw(to_end=True)  # the draw the reset would make: finish it
        if seed is None and (options is None or options.get("scene") is None) and self.pending[j]:
            if self.pending[j][0][2] == self.envs[j].unwrapped.sample_settings():
                scene = self.pending[j].pop(0)[0]
                if isinstance(scene, Exception):
                    raise scene
                return self.envs[j].reset(options={**(options or {}), "scene": scene})
            self.forget(j)  # sampled with other settings: the reset samples afresh
        if seed is not None:
            self.pending[j] = []  # the reseed replaces the generator: the scenes are stale
        return self.envs[j].reset(seed=seed, options=options)

    # -- the vector env's commands ----------------------------------------------------
    def reset(self, seeds: Sequence[int | None], options: dict | list | None, mask: Sequence[bool]) -> list[tuple]:
        """``(obs, info)`` of each env whose ``mask`` entry is True, ``(None, {})`` for the others.

        ``options``: one dict for every env, or a list of one per env (SB3's ``set_options``).
        """
        each = options if isinstance(options, list) else [options] * len(self.envs)
        return [
            self._reset(j, seed, opts) if on else (None, {})
            for j, (seed, opts, on) in enumerate(zip(seeds, each, mask))
        ]

    def step(self, actions: Sequence[Any]) -> list[tuple]:
        """``(obs, reward, terminated, truncated, info)`` of each env, autoresets included."""
        out = []
        for j, (env, action) in enumerate(zip(self.envs, actions)):
            if self.mode == AutoresetMode.NEXT_STEP and self.autoreset[j]:
                obs, info = self._reset(j)
                result = (obs, 0.0, False, False, info)
            else:
                if self.mode == AutoresetMode.DISABLED and self.autoreset[j]:
                    raise RuntimeError(f"env {j} has ended (autoreset_mode=DISABLED): reset it with reset_mask")
                result = env.step(action)
                if self.mode == AutoresetMode.SAME_STEP and (result[2] or result[3]):
                    obs, info = self._reset(j)
                    result = (obs, *result[1:4], {"final_info": result[4], "final_obs": result[0], **info})
            self.autoreset[j] = bool(result[2] or result[3])
            out.append(result)
        return out

    def call(
        self, name: str, args: tuple = (), kwargs: dict | None = None, mask: Sequence[bool] | None = None
    ) -> list[Any]:
        """Each env's ``name`` (called with ``args``, ``kwargs`` when it is a method; None where ``mask`` is False)."""
        if name in RESERVED:
            raise ValueError(f"call({name!r}): use the vector env's own {name}() instead")
        if name not in READ_ONLY:
            self.forget()
        out = []
        for j, env in enumerate(self.envs):
            if mask is not None and not mask[j]:
                out.append(None)
                continue
            attr = env.get_wrapper_attr(name)
            out.append(attr(*args, **(kwargs or {})) if callable(attr) else attr)
        return out

    def set_attr(self, name: str, values: Sequence[Any], mask: Sequence[bool] | None = None) -> None:
        """Set ``name`` to ``values[j]`` on env ``j`` (only where ``mask`` is True, if given)."""
        self.forget()
        for j, (env, value) in enumerate(zip(self.envs, values)):
            if mask is None or mask[j]:
                env.set_wrapper_attr(name, value)

    def is_wrapped(self, wrapper: type[gym.Wrapper]) -> list[bool]:
        """Whether each env is wrapped in ``wrapper`` (SB3's ``env_is_wrapped``)."""
        out = []
        for env in self.envs:
            while isinstance(env, gym.Wrapper) and not isinstance(env, wrapper):
                env = env.env
            out.append(isinstance(env, wrapper))
        return out

    def close(self) -> None:
        """Close every env."""
        for env in self.envs:
            env.close()
