"""Scene banks: the scenes of seeds 0..K-1 sampled once, so a seeded reset only reads one.

A bank holds, for each seed, exactly the scene ``env.reset(seed=seed)`` would sample
and the state ``np_random`` is left in, so episodes are the same with and without it.
``dual-retrieval bank build`` fills one per setting, in the user cache
(:func:`~dual_retrieval_env.bank.settings.bank_dir`).

Modules, each importing only those below it (``pyproject.toml``, import-linter):

* :mod:`~dual_retrieval_env.bank.source`: what an env's seeded reset reads (its
  ``scene_bank`` argument), and when it falls back to sampling.
* :mod:`~dual_retrieval_env.bank.build`: sampling a bank's seeds as the env's resets do.
* :mod:`~dual_retrieval_env.bank.store`: the bank's arrays, its ``.npz`` file, read
  once per process.
* :mod:`~dual_retrieval_env.bank.settings`: what the scenes depend on, and the key
  naming the file.
"""
