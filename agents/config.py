"""The options of one training run, in one place: :class:`TrainConfig`.

``dual-retrieval train`` fills it from its flags, :func:`agents.train.train` from its
keyword arguments; :meth:`TrainConfig.validate` is the one argument check of both.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents import ALGOS
from agents.envs import DEFAULT_ENV_ID
from dual_retrieval_env import ENV_IDS
from dual_retrieval_env.env import MOTION_ALIASES, MOTIONS

__all__ = ["EVAL_SEED", "POLICIES", "PRESETS", "TrainConfig", "VEC_ENVS"]

#: First reset seed of the held-out evaluation scenes used during training.
EVAL_SEED = 10_000
#: How the training envs run: one per subprocess, in this process, several per subprocess
#: (``envs_per_worker``, :class:`agents.batched.BatchedVecEnv`), or by ``n_envs`` and ``envs_per_worker``.
VEC_ENVS: tuple[str, ...] = ("auto", "subproc", "dummy", "batched")
#: The networks: ``mlp``, SB3's flattened observation into separate policy and value MLPs, and
#: ``set``, the permutation-equivariant set encoder (:mod:`agents.set_encoder`).
POLICIES: tuple[str, ...] = ("mlp", "set")

#: Named option sets (``dual-retrieval train --preset NAME``): :class:`TrainConfig` fields
#: over its defaults; flags given beside a preset override it. ``mlp`` is the defaults
#: themselves. ``set-encoder`` is the shipped allocator's recipe: the set encoder on the
#: asynchronous schedule, a curriculum over N from 8 to 20 in 32 object slots, evaluated
#: at N = 16, with 4 envs in 2 workers of the batched vector env.
PRESETS: dict[str, dict[str, Any]] = {
    "mlp": {},
    "set-encoder": dict(
        policy="set",
        env_id="DualRetrieval-v1",
        n_objects=16,
        max_objects=32,
        curriculum=(8, 20),
        curriculum_ramp=0.5,
        timesteps=1_000_000,
        n_envs=4,
        envs_per_worker=2,
        imitate="makespan",
        imitate_episodes=16_000,
        net_arch=(64,),
        learning_rate=1e-4,
        batch_size=256,
        n_epochs=5,
        ent_coef=0.003,
        eval_freq=10_000,
        eval_episodes=40,
        checkpoint_freq=25_000,
    ),
}


@dataclass(frozen=True)
class TrainConfig:
    """Every option of a training run (module docs of :mod:`agents.trainer` for the choices).

    Attributes:
        algo: One of :data:`agents.ALGOS`.
        n_objects: Objects per scene (N); with a ``curriculum``, the N of the held-out evaluation.
        timesteps: Environment steps (tasks) to train for, summed over envs.
        n_envs: Parallel training envs.
        motion: ``"geometric"`` (fast, geometry-only) or ``"planned"`` (PyBullet).
        seed: Seed of the model and of the training envs (``seed + i`` for env i).
        out: Output directory (created).
        eval_freq: Held-out evaluation every this many steps (0 disables).
        eval_episodes: Held-out scenes per evaluation (seeds 10_000...).
        checkpoint_freq: Checkpoint every this many steps (0 disables).
        max_objects: Object slots of the env (default ``n_objects``, or the curriculum's
            largest N).
        reward: The env's reward mode, ``"makespan"`` or ``"turn_taking"``.
        reward_scale: Factor on training rewards (not on evaluation rewards).
        net_arch: Hidden layer sizes of the policy and of the value MLP (``set``: of the
            pair scorer and of the value head).
        learning_rate, n_steps, batch_size, n_epochs, gamma, gae_lambda, ent_coef:
            MaskablePPO hyperparameters (``n_steps`` per env per rollout).
        vec_env: ``"subproc"``, ``"dummy"``, ``"batched"`` or ``"auto"`` (batched when
            :attr:`per_worker` > 1, else subproc when ``n_envs > 1``, else dummy).
        envs_per_worker: training envs per worker process of the batched vector env
            (``n_envs / envs_per_worker`` workers; a divisor of ``n_envs``). None: as
            few per worker as the cores allow (:attr:`per_worker`). The episodes do not
            depend on it, only the speed.
        progress_bar: SB3's progress bar (needs tqdm and rich; skipped with a
            warning when rich is missing).
        verbose: SB3 verbosity.
        env_kwargs: Extra ``gym.make`` arguments (e.g. ``speed``).
        max_wall_time: Stop (and save) after this many seconds even if fewer
            than ``timesteps`` steps were taken (None: no limit).
        policy: One of :data:`POLICIES`.
        env_id: The registered env id trained and evaluated on
            (``DualRetrieval-v1``: asynchronous MMAS, whose makespan reward times
            each arm's actions as early as the other arm allows).
        curriculum: ``(low, high)``: training episodes draw N from ``[low, upper]``,
            ``upper`` growing from ``low`` to ``high`` over the first
            ``curriculum_ramp`` of training (:class:`agents.envs.ObjectCountCurriculum`);
            None: every scene has ``n_objects``.
        curriculum_ramp: The fraction of ``timesteps`` over which ``upper`` grows.
        d_model, n_heads, n_layers: The set encoder's token width, attention heads
            and layers (``policy="set"``).
        resume: Continue the run in ``out`` from its latest model or checkpoint
            (up to ``timesteps`` in total); a new run if there is none.
        imitate: A built-in policy whose decisions a new model first imitates
            (:mod:`agents.imitation`), e.g. ``"makespan"``; None: PPO from scratch.
        imitate_episodes, imitate_epochs: The demonstration scenes (N over the
            curriculum's range, or ``n_objects``) and the passes over them.
    """

    algo: str = "maskable-ppo"
    n_objects: int = 12
    timesteps: int = 200_000
    n_envs: int = 8
    motion: str = "geometric"
    seed: int = 0
    out: str | Path = "runs/x"
    eval_freq: int = 10_000
    eval_episodes: int = 20
    checkpoint_freq: int = 50_000
    max_objects: int | None = None
    reward: str = "makespan"
    reward_scale: float = 0.1
    net_arch: Sequence[int] = (128, 128)
    learning_rate: float = 3e-4
    n_steps: int = 256
    batch_size: int = 128
    n_epochs: int = 10
    gamma: float = 1.0
    gae_lambda: float = 0.95
    ent_coef: float = 0.01
    vec_env: str = "auto"
    envs_per_worker: int | None = None
    progress_bar: bool = True
    verbose: int = 0
    env_kwargs: dict[str, Any] | None = field(default=None, hash=False)
    max_wall_time: float | None = None
    policy: str = "mlp"
    env_id: str = DEFAULT_ENV_ID
    curriculum: tuple[int, int] | None = None
    curriculum_ramp: float = 0.5
    d_model: int = 64
    n_heads: int = 4
    n_layers: int = 2
    resume: bool = False
    imitate: str | None = None
    imitate_episodes: int = 6000
    imitate_epochs: int = 20

    @classmethod
    def from_preset(cls, name: str, **options: Any) -> TrainConfig:
        """The config of preset ``name`` (:data:`PRESETS`), with ``options`` over it.

        Raises:
            ValueError: For an unknown preset.
        """
        if name not in PRESETS:
            raise ValueError(f"preset must be one of {list(PRESETS)}, got {name!r}")
        return cls(**{**PRESETS[name], **options})

    def validate(self) -> None:
        """Refuse bad options before anything is built.

        Raises:
            ValueError: Naming the first bad option (the env checks its own arguments).
        """
        if self.algo not in ALGOS:
            raise ValueError(f"algo must be one of {list(ALGOS)}, got {self.algo!r}")
        if self.motion not in MOTIONS and self.motion not in MOTION_ALIASES:  # the env warns for an alias
            raise ValueError(f"motion must be one of {list(MOTIONS)}, got {self.motion!r}")
        for name, low in (
            ("timesteps", 1),
            ("n_envs", 1),
            ("n_steps", 2),
            ("batch_size", 2),
            ("n_epochs", 1),
            ("eval_freq", 0),
            ("eval_episodes", 0),
            ("checkpoint_freq", 0),
            ("per_worker", 1),  # envs_per_worker, or what None stands for
            ("d_model", 1),
            ("n_heads", 1),
            ("n_layers", 1),
            ("imitate_episodes", 1),
            ("imitate_epochs", 1),
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
                name = "envs_per_worker" if name == "per_worker" else name
                raise ValueError(f"{name} must be an integer >= {low}, got {v!r}")
        if self.vec_env not in VEC_ENVS:
            raise ValueError(f"vec_env must be one of {list(VEC_ENVS)}, got {self.vec_env!r}")
        if self.vec_kind == "batched" and self.n_envs % self.per_worker:
            raise ValueError(f"n_envs ({self.n_envs}) must be a multiple of envs_per_worker ({self.per_worker})")
        if self.max_wall_time is not None and not self.max_wall_time > 0:
            raise ValueError(f"max_wall_time must be positive, got {self.max_wall_time!r}")
        if not self.reward_scale > 0:
            raise ValueError(f"reward_scale must be positive, got {self.reward_scale!r}")
        if self.policy not in POLICIES:
            raise ValueError(f"policy must be one of {list(POLICIES)}, got {self.policy!r}")
        if self.env_id not in ENV_IDS:
            raise ValueError(f"env_id must be one of {list(ENV_IDS)}, got {self.env_id!r}")
        if self.policy == "set" and self.d_model % self.n_heads:
            raise ValueError(f"d_model ({self.d_model}) must be a multiple of n_heads ({self.n_heads})")
        self._validate_imitation()
        self._validate_curriculum()

    def _validate_imitation(self) -> None:
        if self.imitate is None:
            return
        from baselines import POLICY_NAMES

        if self.imitate not in POLICY_NAMES:
            raise ValueError(f"imitate must be a built-in policy {list(POLICY_NAMES)}, got {self.imitate!r}")

    def _validate_curriculum(self) -> None:
        if self.curriculum is None:
            return
        low, high = self.curriculum
        slots = self.slots
        if not 2 <= low <= high or high > slots or self.n_objects > slots:
            raise ValueError(
                f"curriculum {low}..{high} and n_objects {self.n_objects} must be at least 2 and fit "
                f"max_objects = {slots} (low <= high)"
            )
        if not 0.0 <= self.curriculum_ramp <= 1.0:
            raise ValueError(f"curriculum_ramp must be in [0, 1], got {self.curriculum_ramp!r}")

    @property
    def slots(self) -> int:
        """The env's object slots: ``max_objects``, else the largest N trained or evaluated on."""
        if self.max_objects is not None:
            return self.max_objects
        return max(self.n_objects, self.curriculum[1]) if self.curriculum else self.n_objects

    def make_kwargs(self, training: bool = False) -> dict[str, Any]:
        """The ``gym.make`` arguments of the evaluation envs, or of the training envs.

        With a curriculum, a training env is made with the range's largest N (the env
        checks that such scenes can be sampled; the curriculum sets each episode's).
        """
        n = self.curriculum[1] if training and self.curriculum else self.n_objects
        kwargs = dict(self.env_kwargs or {}, n_objects=n, motion=self.motion, reward=self.reward)
        if self.max_objects is not None or self.curriculum:
            kwargs["max_objects"] = self.slots
        return kwargs

    def curriculum_kwargs(self, index: int, start: int = 0) -> dict[str, Any] | None:
        """The :class:`~agents.envs.ObjectCountCurriculum` arguments of training env ``index`` (None: none).

        Args:
            index: The env's index among the training envs.
            start: The steps already trained (a resumed run draws other N than the first).
        """
        if self.curriculum is None:
            return None
        low, high = self.curriculum
        return dict(low=low, high=high, ramp=self.curriculum_ramp, seed=[self.seed, index, start])

    @property
    def vec_kind(self) -> str:
        """How the training envs run: ``"subproc"``, ``"dummy"`` or ``"batched"`` (``vec_env`` resolved)."""
        if self.vec_env != "auto":
            return self.vec_env
        return "batched" if self.per_worker > 1 else "subproc" if self.n_envs > 1 else "dummy"

    @property
    def per_worker(self) -> int:
        """Training envs per worker process: ``envs_per_worker``, or if None ``n_envs`` over
        the most workers that divide it and the machine's cores can run at once.

        On 2 cores the default 8 envs run 4 per worker: each worker steps its envs in
        one round trip, and the policy acts on all 8 in one forward pass, which trains
        about twice as many steps per second as 2 envs in 2 subprocesses (482 against
        241 in the training table of ``python benchmarks/run.py``).
        """
        if self.envs_per_worker is not None:
            return self.envs_per_worker
        n = self.n_envs
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            return 1  # validate() names the bad n_envs
        cores = os.cpu_count() or 1
        workers = max(d for d in range(1, min(n, cores) + 1) if n % d == 0)
        return n // workers

    @property
    def use_subproc(self) -> bool:
        """Whether the training envs run in subprocesses (one or several per process)."""
        return self.vec_kind != "dummy"

    def hyperparameters(self) -> dict[str, Any]:
        """MaskablePPO's hyperparameters as run (the batch no larger than a rollout)."""
        encoder = dict(d_model=self.d_model, n_heads=self.n_heads, n_layers=self.n_layers)
        return dict(
            policy=self.policy,
            **(encoder if self.policy == "set" else {}),
            net_arch=list(self.net_arch),
            learning_rate=self.learning_rate,
            n_steps=self.n_steps,
            batch_size=min(self.batch_size, self.n_steps * self.n_envs),
            n_epochs=self.n_epochs,
            gamma=self.gamma,
            gae_lambda=self.gae_lambda,
            ent_coef=self.ent_coef,
        )
