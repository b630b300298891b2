"""Loading a trained allocator behind the baselines' policy interface."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from agents.extra import require_rl
from baselines.policies.base import Bookkeeping


class AgentPolicy(Bookkeeping):
    """A trained MaskablePPO model as a policy: ``policy(obs, info) -> action``.

    The action is ``model.predict(obs, action_masks=info["action_mask"],
    deterministic=True)``; should it be masked anyway (it cannot be with a masked
    categorical distribution, but the check is cheap), the lowest unmasked action
    is returned instead, and counted in ``stats["repaired"]``.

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
        if mask.shape != (self.n_actions,):
            raise ValueError(
                f"action mask has {mask.size} entries; the model at {self.path} "
                f"has {self.n_actions} actions "
                "(make the env with the max_objects the model was trained with)"
            )
        x = {}
        for k, shape in self._shapes.items():
            v = np.asarray(obs[k], dtype=np.float32)
            if v.shape != shape:
                raise ValueError(f"observation {k!r} has shape {v.shape}; the model expects {shape}")
            x[k] = v
        if mask.any():
            threads = self._torch.get_num_threads()
            self._torch.set_num_threads(1)  # a tiny MLP: intra-op threads only add latency (~10x here)
            try:
                action, _ = self.model.predict(x, action_masks=mask, deterministic=True)
            finally:
                self._torch.set_num_threads(threads)
            action = int(np.asarray(action).reshape(-1)[0])
            if not mask[action]:
                action = int(np.flatnonzero(mask)[0])
                self.stats["repaired"] += 1
        else:  # nothing is valid: any action; the env will report it
            action = 0
        return action

    def __repr__(self) -> str:
        return f"AgentPolicy({str(self.path)!r})"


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


def load_policy(path: str | Path, device: str = "cpu") -> AgentPolicy:
    """Load a model saved by :func:`agents.train.train` as a policy.

    Args:
        path: A ``.zip`` written by training (``model.zip``, ``best_model.zip``, a
            checkpoint) or the training output directory.
        device: Torch device (the models are small; CPU is the default).

    Raises:
        MissingExtraError: Without torch / stable-baselines3 / sb3-contrib.
        FileNotFoundError: If there is no model file at ``path``.
        ValueError: If the file is not a loadable MaskablePPO model.
    """
    require_rl("loading a trained allocator")
    from sb3_contrib import MaskablePPO

    p = resolve_model_path(path)
    cfg_file = p.parent / "config.json"
    if not cfg_file.exists() and p.parent.name == "checkpoints":
        cfg_file = p.parent.parent / "config.json"
    config = json.loads(cfg_file.read_text()) if cfg_file.exists() else {}
    try:
        model = MaskablePPO.load(p, device=device)
    except Exception as e:  # zipfile / pickle / shape errors from SB3
        raise ValueError(f"cannot load a MaskablePPO model from {p}: {e}") from e
    return AgentPolicy(model, p, config)
