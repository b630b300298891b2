"""The failed-pair rule is one transition, shared by the env and the planners.

DESIGN: a failed (robot, object) pair stays masked until the next successful
relocation, then it is retried, and every planner uses the same rule. The env and
the search tree both step through :meth:`Scene.after_relocation`; these tests pin
that the planners' simulated states equal the env's real ones.
"""

from __future__ import annotations

import gymnasium as gym
from hand_scenes import fig3a

import dual_retrieval_env  # noqa: F401 - registers DualRetrieval-v0
from baselines import search_allocation
from baselines.policies.search import PlanChain
from dual_retrieval_env import tgraph


def test_after_relocation_clears_failed_pairs():
    s = fig3a().with_failed(1, 2)
    after = s.after_relocation(1)
    assert after.removed == frozenset({1}) and after.failed == frozenset()
    assert s.without(1).failed == {(1, 2)}  # ``without`` alone keeps them: not the env's rule


def test_env_and_plan_chain_reach_the_same_state():
    # Robot 1 has failed on o3 (index 2); robot 0 relocates o1 (index 1).
    scene = fig3a().with_failed(1, 2)
    env = gym.make("DualRetrieval-v0", n_objects=scene.n_objects, motion="geometric")
    try:
        env.reset(seed=0, options={"scene": scene})
        _, _, _, _, info = env.step(env.unwrapped.encode(1, 0))
    finally:
        env.close()
    chain = PlanChain(scene, tgraph.plans(scene))
    assert chain.objects(0, 1) == (1,)
    assert chain.state(0, 1) == info["scene"]
    assert chain.state(0, 1).failed == frozenset()
    # Robot 1's failure on o3 is retried after the relocation, so both robots may take it.
    assert chain.robots(0, 1) == [0, 1]


def test_search_alternates_once_the_failure_is_retried():
    # Keeping the failed pair would force robot 0 to do o1 and o3 back to back.
    alloc, _, _ = search_allocation(fig3a().with_failed(1, 2))
    assert alloc is not None
    assert alloc.tasks == [(1, 0), (2, 1), (0, 0)]
    assert alloc.cost == 0
