"""The Franka Panda without a simulator: kinematics, hulls, reach, and durations (numpy, numba).

* :mod:`~dual_retrieval_env.arm.kinematics`: forward kinematics and the lower links as points.
* :mod:`~dual_retrieval_env.arm.hulls`: the collision hulls pybullet collides, posed in numpy.
* :mod:`~dual_retrieval_env.arm.capability`: where an arm can make a side grasp (the
  measured capability map, a pure lookup) and the keys a map depends on;
  :mod:`~dual_retrieval_env.arm.capability_kernel`: its lookups, compiled (numba).
* :mod:`~dual_retrieval_env.arm.footprint`: the forearm posed in the map's postures.
* :mod:`~dual_retrieval_env.arm.time_parameterisation`: durations a real Panda takes
  along a joint path (datasheet velocity, acceleration and jerk limits, through ruckig).
"""
