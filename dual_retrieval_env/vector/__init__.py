"""Batched vector envs: W worker processes, each stepping K envs in turn.

* :mod:`~dual_retrieval_env.vector.vector_env`: ``BatchedVectorEnv``, a Gymnasium vector env.
* :mod:`~dual_retrieval_env.vector.pool`: the worker processes, one reply per command.
* :mod:`~dual_retrieval_env.vector.env_batch`: K envs stepped with a vector env's autoreset.
"""
