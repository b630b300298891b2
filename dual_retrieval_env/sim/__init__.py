"""The simulator: one PyBullet DIRECT client per env, and the only pybullet import.

* :mod:`~dual_retrieval_env.sim.bullet`: the pybullet import, silenced, and the helpers
  that need no client.
* :mod:`~dual_retrieval_env.sim.client`: :class:`~dual_retrieval_env.sim.client.Sim`,
  the client of one env: its bodies, poses and contact queries.
* :mod:`~dual_retrieval_env.sim.bodies`: building the static world (shelf, side tables,
  cylinders).
* :mod:`~dual_retrieval_env.sim.focus`: the broadphase focus of planning queries.
* :mod:`~dual_retrieval_env.sim.geometry`: bodies' collision shapes, for the separation
  certificates.
* :mod:`~dual_retrieval_env.sim.dynamics`: the calls of dynamic execution (physics mode).
"""
