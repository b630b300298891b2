"""dual-retrieval-env: two Panda arms retrieving a target from a cluttered shelf.

Importing the package registers the Gymnasium ids ``DualRetrieval-v0`` (the paper's
synchronised MMAS) and ``DualRetrieval-v1`` (asynchronous MMAS) (so
``gym.register_envs(dual_retrieval_env)`` works too), with a truncation limit of
:data:`MAX_EPISODE_STEPS` steps, and wires :meth:`Scene.sample` to
:func:`dual_retrieval_env.sampling.sample_scene` (the package is the composition
root: the world layer does not import the planning layer, see ``docs/design.md``).
"""

import importlib
import warnings

from gymnasium.envs.registration import register, registry

from dual_retrieval_env.world import scene as _scene
from dual_retrieval_env.world.scene import Scene, SceneObject, Shelf

__all__ = [
    "ASYNC_ENV_ID",
    "DualRetrievalEnv",
    "ENV_ID",
    "ENV_IDS",
    "MAX_EPISODE_STEPS",
    "Scene",
    "SceneObject",
    "Shelf",
    "motion_feasible",
    "tgraph",
]
__version__ = "0.1.0"

#: The paper's env: MMAS in synchronised steps (``schedule="sync"``).
ENV_ID = "DualRetrieval-v0"
#: The same env with asynchronous MMAS by default (``schedule="async"``): each arm starts
#: its next action as soon as it, the shelf and the other arm allow.
ASYNC_ENV_ID = "DualRetrieval-v1"
#: Every registered id, and the schedule it defaults to.
ENV_IDS = {ENV_ID: "sync", ASYNC_ENV_ID: "async"}
#: Env steps allowed per object slot: a step relocates one object or fails one pair.
STEPS_PER_OBJECT = 4
#: The truncation limit of ``DualRetrieval-v0`` (the one source of it): ``STEPS_PER_OBJECT``
#: steps for each of up to 40 objects, i.e. 160, whatever ``max_objects`` is.
MAX_EPISODE_STEPS = STEPS_PER_OBJECT * 40


def _sample_scene(*args, **kwargs) -> Scene:
    """:func:`dual_retrieval_env.sampling.sample_scene`, imported on first use (it needs the T-graph)."""
    from dual_retrieval_env.sampling import sample_scene

    return sample_scene(*args, **kwargs)


_scene.register_sampler(_sample_scene)

# v0 is not out of date: it is the paper's synchronised MMAS, kept episode for episode
# beside v1. Gymnasium's make() would warn that a newer version exists; not for this id.
warnings.filterwarnings("ignore", message=r".*DualRetrieval-v0 is out of date", category=DeprecationWarning)

for _id, _schedule in ENV_IDS.items():
    if _id not in registry:
        register(
            id=_id,
            entry_point="dual_retrieval_env.env:DualRetrievalEnv",
            # gym.make_vec(..., vectorization_mode="vector_entry_point", workers=W): K = num_envs / W envs per process.
            vector_entry_point="dual_retrieval_env.vector.vector_env:BatchedVectorEnv",
            max_episode_steps=MAX_EPISODE_STEPS,
            disable_env_checker=False,
            kwargs={"schedule": _schedule},
        )


def __getattr__(name: str):
    # Lazy, to keep `import dual_retrieval_env` light: the env and the T-graph pull in
    # the planners and networkx.
    if name == "DualRetrievalEnv":
        from dual_retrieval_env.env import DualRetrievalEnv

        return DualRetrievalEnv
    if name == "motion_feasible":
        from dual_retrieval_env.validation import motion_feasible

        return motion_feasible
    if name == "tgraph":  # a subpackage: `dual_retrieval_env.tgraph` works without importing it first
        return importlib.import_module("dual_retrieval_env.tgraph")
    raise AttributeError(f"module 'dual_retrieval_env' has no attribute {name!r}")
