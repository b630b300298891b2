"""The experiment harness: the same instances for every policy, into a results directory.

* :mod:`~baselines.bench.sweep`: a grid of benches from one TOML file.
* :mod:`~baselines.bench.report`: CSV, summary JSON, the paper's tables, plots.
* :mod:`~baselines.bench.runner`: one bench on a backend.
* :mod:`~baselines.bench.paired`: paired comparison on identical instances.
* :mod:`~baselines.bench.backends`: this process, a local process pool, or Ray.
* :mod:`~baselines.bench.results`: the crash-safe episode log, its manifest and lock.
* :mod:`~baselines.bench.jobs`: one (policy, instance) job, its episode and CSV row.
* :mod:`~baselines.bench.instances`: the benchmark instances.
"""
