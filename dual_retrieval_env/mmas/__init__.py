"""Minimum makespan action sequencing (MMAS, the paper's subproblem C) and its executors.

* :mod:`~dual_retrieval_env.mmas.schedule`: the paper's schedule in synchronised steps,
  built online task by task.
* :mod:`~dual_retrieval_env.mmas.timeline`: the same in continuous time (asynchronous MMAS).
* :mod:`~dual_retrieval_env.mmas.time_model`: the fitted time model of geometry-only
  mode (durations and conflicts without a simulator).
* :mod:`~dual_retrieval_env.mmas.executors`: the executors' interface (the env's hooks in every
  mode) and how a relocation task is carried out, geometry only or with planned arms.
* :mod:`~dual_retrieval_env.mmas.physics`: the physics executor (``motion="physics"``).
* :mod:`~dual_retrieval_env.mmas.dynamic_execution`: one schedule step run in a dynamic
  simulation (torque-limited arms, force-closed fingers).
"""
