"""Measuring what the planners read: capability maps and the arms' layout (needs pybullet).

* :mod:`~dual_retrieval_env.calibration.capability_maps`: measuring a capability map with
  the motion layer.
* :mod:`~dual_retrieval_env.calibration.layout`: the criterion the default layout was
  chosen by.
"""
