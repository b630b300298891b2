"""The world model: a retrieval instance and what every layer above reads of it (pure).

Modules, each importing only those below it (``pyproject.toml``, import-linter):

* :mod:`~dual_retrieval_env.world.scene`: the shelf, the robots, the objects and the
  target; JSON round trips and the scene's invariants.
* :mod:`~dual_retrieval_env.world.places`: the predefined places outside the shelf
  (standby poses, place slots).
* :mod:`~dual_retrieval_env.world.pairs`: (robot, object) pairs and the action codec.
* :mod:`~dual_retrieval_env.world.checks`: argument validation shared by the env, the
  sampler and the command lines.
* :mod:`~dual_retrieval_env.world.memo`: scene-keyed caches the planners can forget at once.
* :mod:`~dual_retrieval_env.world.wall_clock`: planning time, kept out of every result.
"""
