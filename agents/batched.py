"""An SB3 ``VecEnv`` over the batched env's workers: K training envs per process.

:class:`BatchedVecEnv` runs on :class:`dual_retrieval_env.vector.pool.WorkerPool`, the
transport of :class:`dual_retrieval_env.vector.vector_env.BatchedVectorEnv` (the same worker
core, :class:`~dual_retrieval_env.vector.env_batch.EnvBatch`, with its scene prefetch), and
speaks SB3's vector API: autoreset on the same step (``info["terminal_observation"]``,
``reset_infos``, ``info["TimeLimit.truncated"]``), ``seed`` / ``set_options`` for the
next reset, ``env_method`` (MaskablePPO's ``env_method("action_masks")`` is answered
from the masks the last step reported, with no round trip), ``get_attr``, ``set_attr``, ``env_is_wrapped``. The same env
factories and seeds give the episodes of SB3's ``DummyVecEnv`` (``tests/test_agents.py``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from copy import deepcopy
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from agents.envs import ObjectCountCurriculum
from dual_retrieval_env.vector.pool import WorkerPool

#: Wrappers whose ``reset`` passes seeds and options through: their envs may prefetch scenes.
TRUSTED_WRAPPERS: tuple[type[gym.Wrapper], ...] = (Monitor, ObjectCountCurriculum)


class BatchedVecEnv(VecEnv):
    """``len(env_fns)`` envs in ``workers`` processes (``len(env_fns) / workers`` each).

    Args:
        env_fns: one factory per env (as for ``SubprocVecEnv``; cloudpickled).
        workers: worker processes; a divisor of ``len(env_fns)`` (None: the largest one
            up to the CPU count).
        context: ``"forkserver"`` (default) or ``"spawn"``.
        prefetch: workers sample their envs' next scenes while they wait (not for envs
            whose wrappers change their resets, such as ``agents.envs.SeedCycle``).

    Raises:
        ValueError: when ``workers`` does not divide the number of envs (or is not positive).
    """

    def __init__(
        self,
        env_fns: Sequence[Callable[[], gym.Env]],
        workers: int | None = None,
        context: str = "forkserver",
        prefetch: bool = True,
    ) -> None:
        probe = env_fns[0]()  # spaces here: the env connects no pybullet client before its first reset
        spaces = (probe.observation_space, probe.action_space)
        probe.close()
        self.pool = WorkerPool(
            env_fns, workers, spaces[0], context, AutoresetMode.SAME_STEP, prefetch, TRUSTED_WRAPPERS
        )
        self.workers, self._actions = self.pool.workers, None
        super().__init__(len(env_fns), *spaces)  # asks the envs' render_mode

    def _obs(self):
        return deepcopy(self.pool.observations)

    def _indices(self, indices: VecEnvIndices) -> list[int]:
        return list(range(self.num_envs)) if indices is None else [indices] if isinstance(indices, int) else indices

    def _mask(self, indices: VecEnvIndices) -> list[bool]:
        chosen = set(self._indices(indices))
        return [i in chosen for i in range(self.num_envs)]

    def reset(self):
        """Reset every env with the seeds / options set since the last reset."""
        options = [o or None for o in self._options]
        per_worker = [(s, o, [True] * len(s)) for s, o in zip(self.pool.cut(self._seeds), self.pool.cut(options))]
        self.reset_infos = [info for (info,) in self.pool.request("reset", per_worker)]
        self._reset_seeds()
        self._reset_options()
        return self._obs()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        """Step every env; an ended episode's env resets on the same step (SB3's rule)."""
        results = self.pool.request("step", [(a,) for a in self.pool.cut(list(self._actions))])
        rewards, dones, infos = np.zeros(self.num_envs, dtype=np.float32), np.zeros(self.num_envs, dtype=bool), []
        for i, (reward, terminated, truncated, info) in enumerate(results):
            rewards[i], dones[i] = reward, terminated or truncated
            if dones[i]:  # EnvBatch's SAME_STEP info: the reset's, with the episode's last under final_*
                info = dict(info)
                final, last_obs = info.pop("final_info"), info.pop("final_obs")
                self.reset_infos[i], info = info, {**final, "terminal_observation": last_obs}
            info["TimeLimit.truncated"] = truncated and not terminated
            infos.append(info)
        return self._obs(), rewards, dones, infos

    def close(self) -> None:
        self.pool.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self.env_method(attr_name, indices=indices)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        per_worker = zip(self.pool.cut([value] * self.num_envs), self.pool.cut(self._mask(indices)))
        self.pool.request("set_attr", [(attr_name, v, m) for v, m in per_worker])

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Each chosen env's ``method_name`` (called with the arguments when it is a method).

        ``action_masks`` without arguments is answered from the masks the last reset or
        step reported, with no round trip (they are ``action_masks()`` of those states).
        """
        chosen = self._indices(indices)
        if method_name == "action_masks" and not method_args and not method_kwargs:
            if (masks := self.pool.masks(chosen)) is not None:  # (WorkerPool.masks)
                return masks
        per_worker = [(method_name, method_args, method_kwargs, m) for m in self.pool.cut(self._mask(indices))]
        out = self.pool.request("call", per_worker)
        return [out[i] for i in chosen]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        out = self.pool.request("is_wrapped", [(wrapper_class,)] * self.workers)
        return [out[i] for i in self._indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return self.env_method("render")
