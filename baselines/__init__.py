"""Built-in allocation policies (MMTA): the paper's Search, Greedy, Distance, Random,
plus "makespan" (:class:`MakespanSearchPolicy`: Search's tree, minimising the
time-model makespan instead of the missed turn-takings) and "search-tt" (Search
maximising turn-taking alone, which may relocate more objects; see
:mod:`baselines.search`).

Every policy is a callable object::

    policy = make_policy("search")
    policy.reset(seed=0)
    action = policy(obs, info)      # an unmasked action whenever one exists

Policies read only the env's ``obs`` and ``info`` (the scene snapshot, the plans,
the action mask, the last robot and the end-effector positions); they are pure
(numpy, networkx and the T-graph), with no simulator.
"""

from __future__ import annotations

from functools import partial
from typing import Any, Callable

from baselines.base import AllocationPolicy
from baselines.makespan import MakespanSearchPolicy, makespan_allocation
from baselines.online import DistancePolicy, GreedyPolicy, RandomPolicy
from baselines.search import Allocation, SearchPolicy, search_allocation, uniform_cost_search
from baselines.turn import Turn

#: Registry of the built-in policies: the paper's four in its order, then ours.
POLICIES: dict[str, Callable[..., AllocationPolicy]] = {
    "search": SearchPolicy,
    "greedy": GreedyPolicy,
    "distance": DistancePolicy,
    "random": RandomPolicy,
    "makespan": MakespanSearchPolicy,
    "search-tt": partial(SearchPolicy, fewest_objects=False),
}
POLICY_NAMES: tuple[str, ...] = tuple(POLICIES)


def make_policy(name: str, **kwargs: Any) -> AllocationPolicy:
    """Build a built-in policy by name.

    Args:
        name: One of ``POLICY_NAMES`` (case-insensitive).
        **kwargs: Passed to the policy's constructor (e.g. ``max_nodes`` for search).

    Raises:
        ValueError: For an unknown name; the message lists the valid names.
    """
    key = str(name).strip().lower()
    if key not in POLICIES:
        raise ValueError(f"unknown policy {name!r}; valid names: {', '.join(POLICY_NAMES)}")
    return POLICIES[key](**kwargs)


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
    "makespan_allocation",
    "search_allocation",
    "uniform_cost_search",
]
