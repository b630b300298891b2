"""dual-retrieval-env: two Panda arms retrieving a target from a cluttered shelf.

Importing the package registers the Gymnasium id ``DualRetrieval-v0``.
"""

from gymnasium.envs.registration import register, registry

from dual_retrieval_env.scene import Scene, SceneObject, Shelf

__all__ = ["Scene", "SceneObject", "Shelf", "DualRetrievalEnv"]
__version__ = "0.1.0"

if "DualRetrieval-v0" not in registry:
    register(
        id="DualRetrieval-v0",
        entry_point="dual_retrieval_env.env:DualRetrievalEnv",
        # A task relocates one object or fails one pair; 4 * 40 bounds any episode.
        max_episode_steps=160,
        disable_env_checker=False,
    )


def __getattr__(name: str):
    if name == "DualRetrievalEnv":  # lazy: keeps `import dual_retrieval_env` light
        from dual_retrieval_env.env import DualRetrievalEnv

        return DualRetrievalEnv
    raise AttributeError(name)
