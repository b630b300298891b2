"""The policy registry: built-in names, and plug-ins found through package entry points.

A policy spec is a built-in name (``search``, ``greedy``, ...; :data:`POLICIES`) or
``PREFIX:ARGUMENT`` for a plug-in: a package registers an object under the entry
point group :data:`POLICY_GROUP` whose name is the prefix, e.g. ``agents`` registers
``ppo`` so that ``ppo:PATH`` loads a trained model. The prefix alone is the plug-in
with an empty argument (``ppo``: the model ``agents`` ships). :mod:`baselines` never imports
the plug-in's package; it only asks :mod:`importlib.metadata` for the group.

A plug-in object has ``check(argument) -> None`` (raises ``ValueError`` with a
one-line message on bad input, before any episode runs) and ``load(argument) ->
policy``. Command-line subcommands are found the same way (:data:`COMMAND_GROUP`,
see :mod:`baselines.cli`).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from importlib.metadata import EntryPoint, entry_points
from pathlib import Path
from typing import Any, Protocol

from baselines.policies.base import AllocationPolicy
from baselines.policies.makespan import MakespanSearchPolicy
from baselines.policies.online import DistancePolicy, GreedyPolicy, RandomPolicy
from baselines.policies.search import SearchPolicy

#: Entry-point group of policy plug-ins (name = spec prefix).
POLICY_GROUP = "dual_retrieval_env.policies"
#: Entry-point group of ``dual-retrieval`` subcommands (value: ``register(subparsers)``).
COMMAND_GROUP = "dual_retrieval_env.commands"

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
#: Model file stems that say nothing on their own; their run directory names them.
GENERIC_MODEL_STEMS = ("model", "best_model")


class PolicyPlugin(Protocol):
    """What a :data:`POLICY_GROUP` entry point provides."""

    def check(self, argument: str) -> None:
        """Raise ``ValueError`` (one line) if ``argument`` cannot name a policy."""

    def load(self, argument: str) -> Callable:
        """The policy ``argument`` names."""


def make_policy(name: str, **kwargs: Any) -> AllocationPolicy:
    """Build a policy by name: a built-in one, or a plug-in's spec (``ppo``, ``ppo:PATH``).

    Args:
        name: One of ``POLICY_NAMES`` (case-insensitive), or a plug-in spec.
        **kwargs: Passed to a built-in policy's constructor (e.g. ``max_nodes`` for search).

    Raises:
        ValueError: For an unknown name (the message lists the valid names), a plug-in
            spec it refuses, or keyword arguments for a plug-in.
    """
    key = str(name).strip().lower()
    if key in POLICIES:
        return POLICIES[key](**kwargs)
    prefix, argument = split_spec(str(name).strip())
    if prefix is None:
        extra = "".join(f", {p}, {p}:PATH" for p in plugin_prefixes())
        raise ValueError(f"unknown policy {name!r}; valid names: {', '.join(POLICY_NAMES)}{extra}")
    if kwargs:
        raise ValueError(f"policy {name!r} takes no keyword arguments, got {sorted(kwargs)}")
    plugin = _plugin(name, prefix)
    plugin.check(argument)
    return plugin.load(argument)


def group(name: str) -> dict[str, EntryPoint]:
    """The installed entry points of group ``name``, by entry-point name."""
    return {ep.name: ep for ep in entry_points(group=name)}


def plugin_prefixes() -> tuple[str, ...]:
    """The spec prefixes of the installed policy plug-ins (e.g. ``("ppo",)``)."""
    return tuple(sorted(group(POLICY_GROUP)))


def split_spec(spec: str) -> tuple[str | None, str]:
    """``(prefix, argument)`` of a plug-in spec (``("ppo", "")`` for ``ppo``), ``(None, spec)`` of a built-in name."""
    prefix, _, argument = spec.partition(":")
    return (prefix, argument) if prefix in group(POLICY_GROUP) else (None, spec)


def _plugin(spec: str, prefix: str) -> PolicyPlugin:
    entry = group(POLICY_GROUP)[prefix]
    package = entry.value.split(":")[0].split(".")[0]
    try:
        return entry.load()
    except ImportError as e:
        raise ValueError(f"policy {spec!r} needs the {package!r} package, which cannot be imported ({e})") from None


def check_policy(spec: str) -> str:
    """The normalised spec (built-in names lower-cased); ``ValueError`` if it names no policy."""
    prefix, argument = split_spec(spec)
    if prefix is not None:
        _plugin(spec, prefix).check(argument)
        return spec
    if spec.lower() not in POLICY_NAMES:
        extra = "".join(f" or {p}, {p}:PATH" for p in plugin_prefixes())
        raise ValueError(f"unknown policy {spec!r}; valid: {', '.join(POLICY_NAMES)}{extra}")
    return spec.lower()


def check_policies(specs: list[str] | tuple[str, ...]) -> list[str]:
    """The normalised specs, duplicates dropped; ``ValueError`` for an unknown one or two sharing a label.

    Two policies with one label (:func:`policy_label`) would merge their rows.
    """
    return check_labels(list(dict.fromkeys(map(check_policy, specs))))


def check_labels(specs: list[str]) -> list[str]:
    """``specs`` unchanged; ``ValueError`` if two share a label (their rows would merge)."""
    seen: dict[str, str] = {}
    for spec in specs:
        label = policy_label(spec)
        if label in seen:
            raise ValueError(
                f"policies {seen[label]!r} and {spec!r} would share the label {label!r}; rename a model file"
            )
        seen[label] = spec
    return specs


def resolve_policy(spec: str) -> Callable:
    """A policy from its spec: a built-in name, or ``PREFIX:ARGUMENT`` for a plug-in.

    Raises:
        ValueError: For an unknown name, or when the plug-in cannot be imported.
    """
    prefix, argument = split_spec(spec)
    if prefix is not None:
        return _plugin(spec, prefix).load(argument)
    return make_policy(spec)


def policy_label(spec: str) -> str:
    """The name a policy spec gets in tables and plots.

    ``ppo:runs/a/model.zip`` becomes ``ppo:a/model`` (a generic file name keeps its
    run directory, so two runs' models do not share a label); ``ppo:m/ppo12.zip``
    becomes ``ppo:ppo12``.
    """
    prefix, sep, argument = spec.partition(":")
    if not sep:
        return spec
    path = Path(argument)
    if path.stem in GENERIC_MODEL_STEMS and path.parent.name:
        return f"{prefix}:{path.parent.name}/{path.stem}"
    return f"{prefix}:{path.stem}"
