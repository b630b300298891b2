"""Benchmark instances: the same scenes for every policy.

The paper evaluates every method on an identical set of instances (30 per N).
:func:`sample_instances` draws each (N, episode) scene once, from a seed derived
from the benchmark seed (:func:`instance_seed`), so every policy is reset with
``options={"scene": ...}`` on exactly the same scene; :func:`load_instances` reads
them back from scene files.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dual_retrieval_env.world.scene import Scene

__all__ = ["Instance", "instance_seed", "load_instances", "sample_instances", "save_instances"]


@dataclass(frozen=True)
class Instance:
    """One benchmark instance: a scene shared by every policy.

    Attributes:
        n_objects: Number of objects N.
        episode: Index of the instance among those with the same N.
        seed: Seed of the env reset and of the policy's generator.
        scene: The scene as its JSON dict.
        name: File name of the scene under ``out/scenes/``.
    """

    n_objects: int
    episode: int
    seed: int
    scene: dict
    name: str


def instance_seed(seed: int, n_objects: int, episode: int) -> int:
    """The seed of instance (N, episode), derived from the benchmark seed."""
    return int(np.random.SeedSequence([seed, n_objects, episode]).generate_state(1)[0])


def sample_instances(
    n_objects: Iterable[int], episodes: int, seed: int, robots: Sequence[tuple[float, float]] | None = None
) -> list[Instance]:
    """Sample one scene per (N, episode) with :meth:`Scene.sample`.

    Args:
        n_objects: The N values.
        episodes: Instances per N.
        seed: The benchmark seed (:func:`instance_seed`).
        robots: The layout: robot base positions (x, y); the default layout if None.

    Raises:
        ValueError: If a scene cannot be sampled (e.g. N too large for the shelf).
    """
    out = []
    for n in n_objects:
        for ep in range(episodes):
            s = instance_seed(seed, n, ep)
            kw = {} if robots is None else {"robots": tuple(robots)}
            scene = Scene.sample(n, np.random.default_rng(s), **kw)
            out.append(Instance(n, ep, s, scene.to_dict(), f"n{n:02d}_ep{ep:03d}.json"))
    return out


def load_instances(paths: Sequence[str | Path], seed: int) -> list[Instance]:
    """Instances from scene JSON files (directories are searched for ``*.json``).

    Episodes are numbered per N in file-name order.

    Raises:
        ValueError: If a path does not exist, holds no scene, or a file is not a
            valid scene; the message names the file.
    """
    files: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            files += sorted(p.glob("*.json"))
        elif p.is_file():
            files.append(p)
        else:
            raise ValueError(f"scene path {p} does not exist")
    if not files:
        raise ValueError(f"no scene files in {', '.join(map(str, paths))}")
    scenes = []
    for file in files:
        try:
            scenes.append((file, Scene.load(file)))
        except ValueError as e:
            raise ValueError(f"corrupt scene file {file}: {e}") from None
    counts: dict[int, int] = {}
    out = []
    for _path, scene in scenes:
        n = scene.n_objects
        ep = counts[n] = counts.get(n, -1) + 1
        out.append(Instance(n, ep, instance_seed(seed, n, ep), scene.to_dict(), f"n{n:02d}_ep{ep:03d}.json"))
    return out


def save_instances(instances: Iterable[Instance], directory: str | Path) -> None:
    """Write every instance's scene JSON under ``directory``."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    for inst in instances:
        (directory / inst.name).write_text(json.dumps(inst.scene, indent=2))
