"""Built-in allocation policies (MMTA): the paper's Search, Greedy, Distance, Random,
plus "makespan" (:class:`MakespanSearchPolicy`: Search's tree, minimising the
time-model makespan instead of the missed turn-takings) and "search-tt" (Search
maximising turn-taking alone, which may relocate more objects; see
:mod:`baselines.policies.search`).

Every policy is a callable object::

    policy = make_policy("search")
    policy.reset(seed=0)
    action = policy(obs, info)      # an unmasked action whenever one exists

Policies read only the env's ``obs`` and ``info`` (the scene snapshot, the plans,
the action mask, the last robot and the end-effector positions); they are pure
(numpy, networkx and the T-graph), with no simulator.
"""

from __future__ import annotations

from baselines.policies.base import AllocationPolicy
from baselines.policies.makespan import MakespanSearchPolicy, makespan_allocation
from baselines.policies.online import DistancePolicy, GreedyPolicy, RandomPolicy
from baselines.policies.registry import POLICIES, POLICY_NAMES, make_policy, resolve_policy
from baselines.policies.search import Allocation, SearchPolicy, search_allocation, uniform_cost_search
from baselines.policies.turn import Turn

__all__ = [
    "Allocation",
    "AllocationPolicy",
    "DistancePolicy",
    "GreedyPolicy",
    "MakespanSearchPolicy",
    "POLICIES",
    "POLICY_NAMES",
    "RandomPolicy",
    "SearchPolicy",
    "Turn",
    "make_policy",
    "resolve_policy",
    "makespan_allocation",
    "search_allocation",
    "uniform_cost_search",
]
