"""A permutation-equivariant allocator network: objects as a set, one logit per (object, robot).

Imported only once the rl extra is known to be there (it subclasses torch and SB3 classes).

:class:`SetEncoder` (an SB3 features extractor) turns the env's ``Dict`` observation
into one token per object slot and one per robot, and runs a small Transformer encoder
over them; the object slots that hold no object in the shelf (padding beyond the
scene's N, and objects already relocated) are key-padding-masked, so no token attends
to them. :class:`AllocationHeads` (the policy's ``mlp_extractor``) scores every
(object, robot) pair from the object's token, the robot's token and the pair's own
flags (access, plan membership, failed motion, the offset from the robot's hand), so
the logits are ``max_objects * num_robots`` numbers in the env's action order
(``a = robot * max_objects + obj``), and a permutation of the object slots permutes
them the same way. The value is an MLP over the mean of the present objects' tokens and
the robots' tokens. :class:`SetAllocatorPolicy` is MaskablePPO's actor-critic with these
two parts and no extra linear layer on the logits.

The network never sees N, only the masks, so one model plays any scene whose objects
fit its ``max_objects`` slots (an env with fewer slots is padded by
:class:`agents.policy.AgentPolicy`).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import torch
from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

__all__ = ["AllocationHeads", "SetAllocatorPolicy", "SetEncoder", "object_tokens", "split_features"]

#: Per-object features, then per (object, robot) ones (:func:`object_tokens`).
OBJECT_FEATURES = 6
PAIR_FEATURES = 6
#: Per-robot features: hand position (3), acted last, plan length, then the robot's one-hot.
ROBOT_FEATURES = 5
#: Scales bringing the observation's metres to about unit size (the shelf is 1.1 x 0.5 m).
POSITION_SCALE, RADIUS_SCALE, HEIGHT_SCALE, PLAN_SCALE = 2.0, 25.0, 4.0, 0.1


def object_tokens(obs: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """The raw token features of a batch of observations.

    Args:
        obs: The env's observation, batched: ``positions`` (B, M, 2), ``access`` (B, R, M), ...

    Returns:
        ``objects`` (B, M, 6): position, radius, height, in the shelf, target;
        ``pairs`` (B, R, M, 6): access, first in the robot's plan, in its plan, failed
        motion, offset of the object from the robot's hand (x, y);
        ``robots`` (B, R, 5 + R): hand position, acted last, plan length, one-hot id;
        ``present`` (B, M) bool: the slot holds an object still in the shelf.
    """
    pos = obs["positions"] * POSITION_SCALE
    objects = torch.cat(
        [
            pos,
            (obs["radii"] * RADIUS_SCALE).unsqueeze(-1),
            (obs["heights"] * HEIGHT_SCALE).unsqueeze(-1),
            obs["in_shelf"].unsqueeze(-1),
            obs["target"].unsqueeze(-1),
        ],
        dim=-1,
    )
    hands = obs["ee_positions"] * POSITION_SCALE  # (B, R, 3)
    offset = pos.unsqueeze(1) - hands[:, :, None, :2]  # (B, R, M, 2)
    flags = [obs[k].unsqueeze(-1) for k in ("access", "plan_next", "plan_member", "failed")]
    pairs = torch.cat([*flags, offset], dim=-1)
    batch, r = hands.shape[:2]
    ids = torch.eye(r, dtype=hands.dtype, device=hands.device).expand(batch, r, r)
    robots = torch.cat(
        [hands, obs["last_robot"].unsqueeze(-1), (obs["plan_length"] * PLAN_SCALE).unsqueeze(-1), ids], dim=-1
    )
    present = (obs["valid"] > 0.5) & (obs["in_shelf"] > 0.5)
    return objects, pairs, robots, present


class SetEncoder(BaseFeaturesExtractor):
    """Object and robot tokens through a Transformer encoder (padding masked), flattened for SB3.

    Args:
        observation_space: The env's ``Dict`` space (``max_objects`` M, ``num_robots`` R).
        d_model: Token width.
        n_heads: Attention heads.
        n_layers: Encoder layers.
        ff_dim: Width of each layer's feed-forward block (default ``2 * d_model``).

    The features are, flattened and concatenated: the object tokens (M, d), the robot
    tokens (R, d), the pair features (R, M, 6) and the present mask (M);
    :meth:`split` takes them apart again.
    """

    def __init__(
        self,
        observation_space: gym.spaces.Dict,
        d_model: int = 64,
        n_heads: int = 4,
        n_layers: int = 2,
        ff_dim: int | None = None,
    ) -> None:
        r, m = observation_space["access"].shape
        super().__init__(observation_space, features_dim=m * d_model + r * d_model + r * m * PAIR_FEATURES + m)
        self.max_objects, self.num_robots, self.d_model = m, r, d_model
        # The object embedding sees each robot's pair features too (summed over robots, in robot order).
        self.embed_object = nn.Linear(OBJECT_FEATURES + r * PAIR_FEATURES, d_model)
        self.embed_robot = nn.Linear(ROBOT_FEATURES + r, d_model)
        layer = nn.TransformerEncoderLayer(
            d_model, n_heads, ff_dim or 2 * d_model, dropout=0.0, batch_first=True, norm_first=True
        )
        self.encoder = nn.TransformerEncoder(layer, n_layers, norm=nn.LayerNorm(d_model), enable_nested_tensor=False)

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """The flat features of a batch of observations (class docs).

        Only the slots up to the last one holding an object in some observation of the
        batch are encoded (the env fills its slots from the first); the features of the
        slots after it are zero, as no head reads them.
        """
        objects, pairs, robots, present = object_tokens(obs)
        batch, m = present.shape
        valid = (obs["valid"] > 0.5).any(dim=0).nonzero()
        used = int(valid.max()) + 1 if valid.numel() else 1
        objects, pairs, present_used = objects[:, :used], pairs[:, :, :used], present[:, :used]
        per_object = torch.cat([objects, pairs.permute(0, 2, 1, 3).reshape(batch, used, -1)], dim=-1)
        tokens = torch.cat([self.embed_object(per_object), self.embed_robot(robots)], dim=1)
        # Robot tokens are never masked, so every query has a key to attend to.
        padding = torch.cat([~present_used, present_used.new_zeros(batch, self.num_robots)], dim=1)
        tokens = self.encoder(tokens, src_key_padding_mask=padding)
        object_out = tokens.new_zeros(batch, m, self.d_model)
        object_out[:, :used] = tokens[:, :used]
        pair_out = pairs.new_zeros(batch, self.num_robots, m, PAIR_FEATURES)
        pair_out[:, :, :used] = pairs
        return torch.cat(
            [
                object_out.reshape(batch, -1),
                tokens[:, used:].reshape(batch, -1),
                pair_out.reshape(batch, -1),
                present.to(tokens.dtype),
            ],
            dim=1,
        )

    def split(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """:func:`split_features` of this encoder's output."""
        return split_features(features, self.max_objects, self.num_robots, self.d_model)


def split_features(
    features: torch.Tensor, m: int, r: int, d: int
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(objects (B, M, d), robots (B, R, d), pairs (B, R, M, 6), present (B, M))`` of :class:`SetEncoder`'s output."""
    obj, rob, pairs, present = torch.split(features, [m * d, r * d, r * m * PAIR_FEATURES, m], dim=1)
    batch = features.shape[0]
    return obj.reshape(batch, m, d), rob.reshape(batch, r, d), pairs.reshape(batch, r, m, PAIR_FEATURES), present > 0.5


def _mlp(sizes: list[int]) -> nn.Sequential:
    """Linear layers with ReLU between them (none after the last)."""
    layers: list[nn.Module] = []
    for a, b in zip(sizes, sizes[1:]):
        layers += [nn.Linear(a, b), nn.ReLU()]
    return nn.Sequential(*layers[:-1])


class PairScorer(nn.Module):
    """An MLP over [object token, robot token, pair features], the same for every (object, robot) pair.

    Its first layer is applied to the three parts separately and summed (the same map
    as one linear layer over their concatenation), so an object's token is multiplied
    once, not once per robot.

    Args:
        d_model: Token width.
        hidden: Hidden layer sizes (at least one).
    """

    def __init__(self, d_model: int, hidden: list[int]) -> None:
        super().__init__()
        if not hidden:
            raise ValueError("the pair scorer needs at least one hidden layer (net_arch)")
        self.object = nn.Linear(d_model, hidden[0])
        self.robot = nn.Linear(d_model, hidden[0], bias=False)
        self.pair = nn.Linear(PAIR_FEATURES, hidden[0], bias=False)
        self.rest = nn.Sequential(nn.ReLU(), _mlp([*hidden, 1]))

    def forward(self, objects: torch.Tensor, robots: torch.Tensor, pairs: torch.Tensor) -> torch.Tensor:
        """Scores (B, R, M) of objects (B, M, d), robots (B, R, d) and pair features (B, R, M, 6)."""
        x = self.object(objects).unsqueeze(1) + self.robot(robots).unsqueeze(2) + self.pair(pairs)
        return self.rest(x).squeeze(-1)

    @property
    def last(self) -> nn.Linear:
        """The output layer."""
        return self.rest[-1][-1]


class AllocationHeads(nn.Module):
    """The policy's ``mlp_extractor``: per-pair logits and the value's latent.

    Args:
        encoder: The :class:`SetEncoder` whose features come in.
        pi: Hidden sizes of the pair scorer (an MLP over [object token, robot token,
            pair features], shared by every pair).
        vf: Hidden sizes of the value MLP over [mean present object token, robot tokens].

    Attributes:
        latent_dim_pi: ``max_objects * num_robots``: the logits themselves.
        latent_dim_vf: The last of ``vf``.
    """

    def __init__(self, encoder: SetEncoder, pi: list[int], vf: list[int]) -> None:
        super().__init__()
        self.dims = (encoder.max_objects, encoder.num_robots, encoder.d_model)
        d, r = encoder.d_model, encoder.num_robots
        self.score = PairScorer(d, pi)
        self.value = nn.Sequential(_mlp([d * (1 + r), *vf]), nn.ReLU())
        self.latent_dim_pi = encoder.max_objects * r
        self.latent_dim_vf = vf[-1]

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(logits, value latent)`` of a batch of features."""
        return self.forward_actor(features), self.forward_critic(features)

    def forward_actor(self, features: torch.Tensor) -> torch.Tensor:
        """Logits (B, R * M) in the env's action order, ``robot * max_objects + obj``."""
        objects, robots, pairs, _ = split_features(features, *self.dims)
        return self.score(objects, robots, pairs).reshape(features.shape[0], -1)

    def forward_critic(self, features: torch.Tensor) -> torch.Tensor:
        """The value's latent from the pooled present objects and the robots."""
        objects, robots, _, present = split_features(features, *self.dims)
        weight = present.to(objects.dtype).unsqueeze(-1)
        pooled = (objects * weight).sum(1) / weight.sum(1).clamp(min=1.0)
        return self.value(torch.cat([pooled, robots.flatten(1)], dim=1))


class SetAllocatorPolicy(MaskableActorCriticPolicy):
    """MaskablePPO's actor-critic over :class:`SetEncoder` and :class:`AllocationHeads`.

    Takes MaskablePPO's policy arguments; ``features_extractor_kwargs`` go to
    :class:`SetEncoder` (``d_model``, ``n_heads``, ``n_layers``, ``ff_dim``) and
    ``net_arch`` (``dict(pi=[...], vf=[...])`` or one list for both) gives the hidden
    sizes of the heads. The features extractor is shared by the actor and the critic.
    """

    #: Plays envs with fewer object slots, padded (:class:`agents.policy.AgentPolicy`).
    any_object_count = True

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("features_extractor_class", SetEncoder)
        kwargs.setdefault("net_arch", dict(pi=[64], vf=[64]))
        kwargs.setdefault("ortho_init", False)  # the encoder keeps torch's own initialisation
        kwargs["share_features_extractor"] = True
        super().__init__(*args, **kwargs)

    def _build_mlp_extractor(self) -> None:
        arch = self.net_arch if isinstance(self.net_arch, dict) else dict(pi=self.net_arch, vf=self.net_arch)
        self.mlp_extractor = AllocationHeads(self.features_extractor, list(arch["pi"]), list(arch["vf"] or [64]))

    def _build(self, lr_schedule) -> None:
        """The heads, an identity ``action_net`` (the heads give the logits), the value layer, the optimizer."""
        self._build_mlp_extractor()
        self.action_net = nn.Identity()
        self.value_net = nn.Linear(self.mlp_extractor.latent_dim_vf, 1)
        last = self.mlp_extractor.score.last
        nn.init.orthogonal_(last.weight, gain=0.01)  # near-uniform logits at the start, as SB3's action_net
        nn.init.zeros_(last.bias)
        nn.init.orthogonal_(self.value_net.weight, gain=1.0)
        nn.init.zeros_(self.value_net.bias)
        self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)
