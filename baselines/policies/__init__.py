"""The allocation policies (MMTA): the paper's Search and Greedy, its baselines, and ``makespan``.

* :mod:`~baselines.policies.registry`: built-in names and plug-ins, :func:`make_policy`.
* :mod:`~baselines.policies.makespan`: Search's tree with the schedule's makespan as cost.
* :mod:`~baselines.policies.search`: the paper's uniform-cost search (Sec. IV.B.1).
* :mod:`~baselines.policies.online`: Greedy (Sec. IV.B.2), Distance and Random (Sec. V).
* :mod:`~baselines.policies.base`: the interface every policy implements.
* :mod:`~baselines.policies.turn`: one decision turn as a policy sees it.
"""
