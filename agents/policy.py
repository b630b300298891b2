"""Loading a trained allocator behind the baselines' policy interface, the shipped one by default."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from agents.extra import require_rl
from baselines.policies.base import Bookkeeping

#: The allocator shipped in the package (``make_policy("ppo")``, ``--policies ppo``), with its
#: training record beside it (``ppo_set.json``); docs/learning.md says how it was trained.
SHIPPED_MODEL = Path(__file__).resolve().parent / "models" / "ppo_set.zip"


class AgentPolicy(Bookkeeping):
    """A trained MaskablePPO model as a policy: ``policy(obs, info) -> action``.

    The action is ``model.predict(obs, action_masks=info["action_mask"],
    deterministic=True)``; should it be masked anyway (it cannot be with a masked
    categorical distribution, but the check is cheap), the lowest unmasked action
    is returned instead, and counted in ``stats["repaired"]``.

    A model whose policy reads the objects as a set (``any_object_count``, the set
    encoder of :mod:`agents.set_encoder`) plays envs with fewer object slots than it was
    trained with: the observation and the mask are padded with empty slots, and the
    action is mapped back to the env's numbering.

    Attributes:
        model: The loaded ``sb3_contrib.MaskablePPO``.
        path: The model file.
        config: ``config.json`` written next to the model by training, or ``{}``.
        name: ``"ppo"``.
        stats: Per-episode ``allocation_time`` (s), ``decisions`` and ``repaired``.
    """

    name = "ppo"

    def __init__(self, model: Any, path: str | Path, config: Mapping[str, Any] | None = None) -> None:
        import torch

        self._torch = torch
        self.model = model
        self.path = Path(path)
        self.config = dict(config or {})
        self._shapes = {k: tuple(s.shape) for k, s in model.observation_space.spaces.items()}
        self.n_actions = int(model.action_space.n)
        self.num_robots = int(self._shapes["access"][0]) if "access" in self._shapes else 1
        self.pads = bool(getattr(getattr(model, "policy", None), "any_object_count", False))
        self.stats: dict[str, float] = {}
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        """Start an episode. The policy is deterministic; ``seed`` is accepted for the interface."""
        self.start_episode(repaired=0)

    def __call__(self, obs: Mapping[str, Any], info: Mapping[str, Any]) -> int:
        """The model's action for this turn (``robot * max_objects + obj``), always unmasked if any is.

        Raises:
            ValueError: If ``obs`` or the mask does not fit the model's spaces (an env
                with another ``max_objects``).
        """
        return self.timed_decision(lambda: self._decide(obs, info))

    def _decide(self, obs: Mapping[str, Any], info: Mapping[str, Any]) -> int:
        mask = np.asarray(info["action_mask"], dtype=bool).reshape(-1)
        env_slots = mask.size // self.num_robots
        model_slots = self.n_actions // self.num_robots
        padded = self.pads and mask.size % self.num_robots == 0 and env_slots < model_slots
        if mask.shape != (self.n_actions,) and not padded:
            at_most = "at most " if self.pads else ""
            raise ValueError(
                f"action mask has {mask.size} entries; the model at {self.path} "
                f"has {self.n_actions} actions "
                f"(make the env with {at_most}the max_objects the model was trained with)"
            )
        x = {}
        for k, shape in self._shapes.items():
            v = np.asarray(obs[k], dtype=np.float32)
            if padded and v.ndim == len(shape) and all(a <= b for a, b in zip(v.shape, shape)):
                v = _pad(v, shape)
            if v.shape != shape:
                raise ValueError(f"observation {k!r} has shape {v.shape}; the model expects {shape}")
            x[k] = v
        if padded:
            full = np.zeros((self.num_robots, model_slots), dtype=bool)
            full[:, :env_slots] = mask.reshape(self.num_robots, env_slots)
            action = self._act(x, full.reshape(-1))
            robot, obj = divmod(action, model_slots)
            action = robot * env_slots + obj if obj < env_slots else self.n_actions  # out of range: repaired below
            return self._checked(action, mask)
        return self._checked(self._act(x, mask), mask)

    def _act(self, x: dict[str, np.ndarray], mask: np.ndarray) -> int:
        """The model's deterministic action on observation ``x`` under ``mask`` (0 when all is masked)."""
        if mask.any():
            threads = self._torch.get_num_threads()
            self._torch.set_num_threads(1)  # a small network: intra-op threads only add latency (~10x here)
            try:
                action, _ = self.model.predict(x, action_masks=mask, deterministic=True)
            finally:
                self._torch.set_num_threads(threads)
            return int(np.asarray(action).reshape(-1)[0])
        return 0  # nothing is valid: any action; the env will report it

    def _checked(self, action: int, mask: np.ndarray) -> int:
        """``action``, or the lowest unmasked one (counted in ``stats["repaired"]``) if it is masked."""
        if mask.any() and not (0 <= action < mask.size and mask[action]):
            action = int(np.flatnonzero(mask)[0])
            self.stats["repaired"] += 1
        return action

    def __repr__(self) -> str:
        return f"AgentPolicy({str(self.path)!r})"


def _pad(v: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """``v`` in the leading corner of zeros of ``shape`` (empty object slots)."""
    out = np.zeros(shape, dtype=np.float32)
    out[tuple(slice(0, n) for n in v.shape)] = v
    return out


def resolve_model_path(path: str | Path) -> Path:
    """``path`` itself, or ``path/model.zip`` for a training output directory.

    Raises:
        FileNotFoundError: If there is no such model file.
    """
    p = Path(path)
    if p.is_dir():
        p = p / "model.zip"
    elif not p.exists() and p.suffix != ".zip" and p.with_suffix(".zip").exists():
        p = p.with_suffix(".zip")
    if not p.is_file():
        raise FileNotFoundError(f"no model file at {path}")
    return p


def load_policy(path: str | Path | None = None, device: str = "cpu") -> AgentPolicy:
    """Load a model saved by :func:`agents.train.train` as a policy.

    Args:
        path: A ``.zip`` written by training (``model.zip``, ``best_model.zip``, a
            checkpoint) or the training output directory; None: the shipped model
            (:data:`SHIPPED_MODEL`).
        device: Torch device (the models are small; CPU is the default).

    Raises:
        MissingExtraError: Without torch / stable-baselines3 / sb3-contrib.
        FileNotFoundError: If there is no model file at ``path``.
        ValueError: If the file is not a loadable MaskablePPO model.
    """
    require_rl("loading a trained allocator")
    from sb3_contrib import MaskablePPO

    p = resolve_model_path(SHIPPED_MODEL if path is None else path)
    config = json.loads(cfg_file.read_text()) if (cfg_file := record_of(p)) else {}
    try:
        model = MaskablePPO.load(p, device=device)
    except Exception as e:  # zipfile / pickle / shape errors from SB3
        raise ValueError(f"cannot load a MaskablePPO model from {p}: {e}") from e
    return AgentPolicy(model, p, config)


def record_of(model: Path) -> Path | None:
    """The training record of a model file: ``<stem>.json`` beside it, else its run's ``config.json``."""
    candidates = [model.with_suffix(".json"), model.parent / "config.json"]
    if model.parent.name == "checkpoints":
        candidates.append(model.parent.parent / "config.json")
    return next((c for c in candidates if c.is_file()), None)
