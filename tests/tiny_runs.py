"""The smallest set-encoder network the training tests use: each test adds its run's size."""

from __future__ import annotations

#: A set encoder of one layer of 16-wide tokens on ``DualRetrieval-v1``, evaluated on 2 scenes.
TINY_SET = dict(
    policy="set",
    env_id="DualRetrieval-v1",
    d_model=16,
    n_heads=2,
    n_layers=1,
    net_arch=(16,),
    eval_episodes=2,
    progress_bar=False,
)
