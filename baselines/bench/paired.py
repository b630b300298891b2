"""Paired comparison of policies on identical instances.

Every policy of a bench runs on the same instances, so the fair test of "policy A
is faster than B" is paired: per instance, compare A's makespan with B's. This
module reports, per N and per other policy, the reduction of the reference
policy's mean makespan relative to the other's (the paper's "27.3 % below
Distance"), a 95 % bootstrap confidence interval for it, wins/ties/losses, and
the two-sided sign test's p-value on the wins and losses (robust to the few long
episodes that dominate a mean). Only instances where both policies succeeded are
paired.

:func:`schedule_comparison` pairs the same way across schedules instead of policies:
for each policy, its episodes under asynchronous MMAS against its episodes under the
synchronised one, on the same instances (a sweep with both ``schedules``).

The bootstrap resamples instances with a fixed seed, so reports are reproducible.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

#: Bootstrap resamples for the confidence intervals.
RESAMPLES = 4000
#: Makespans closer than this (s) count as a tie.
TIE = 1e-6


def paired_comparison(
    rows: Sequence[dict[str, Any]], reference: str | None = None, key: str = "makespan"
) -> list[dict[str, Any]]:
    """Compare ``reference`` (default: "search" if present, else the first policy)
    with every other policy, per N, on the instances both solved.

    Args:
        rows: Per-episode rows of a bench (``policy``, ``n_objects``, ``episode``,
            ``success`` and ``key``).
        reference: The policy compared against the others.
        key: The measure compared (lower is better).

    Returns:
        One dict per (N, other policy): ``n_objects``, ``reference``, ``other``,
        ``pairs``, ``reference_mean``, ``other_mean``, ``reduction_pct`` (100 * (1 -
        reference mean / other mean)), ``ci_low_pct``, ``ci_high_pct``, ``wins``,
        ``ties``, ``losses`` (instances where the reference is lower / equal /
        higher), ``sign_p`` (two-sided sign test on wins against losses).
    """
    policies = list(dict.fromkeys(r["policy"] for r in rows))
    if not policies:
        return []
    ref = reference or ("search" if "search" in policies else policies[0])
    if ref not in policies:
        raise ValueError(f"reference policy {ref!r} is not among {policies}")
    value = {(r["policy"], r["n_objects"], r["episode"]): float(r[key]) for r in rows if int(r["success"])}
    out = []
    for n in sorted({r["n_objects"] for r in rows}):
        episodes = sorted({r["episode"] for r in rows if r["n_objects"] == n})
        for other in policies:
            if other == ref:
                continue
            pairs = [
                (value[(ref, n, e)], value[(other, n, e)])
                for e in episodes
                if (ref, n, e) in value and (other, n, e) in value
            ]
            if pairs:
                out.append(_compare(np.array(pairs), n, ref, other))
    return out


def _compare(pairs: np.ndarray, n: int, ref: str, other: str) -> dict[str, Any]:
    a, b = pairs[:, 0], pairs[:, 1]
    rng = np.random.default_rng(0)
    idx = rng.integers(0, len(a), size=(RESAMPLES, len(a)))
    boot = 100.0 * (1.0 - a[idx].mean(axis=1) / b[idx].mean(axis=1))
    diff = b - a
    wins, losses = int((diff > TIE).sum()), int((diff < -TIE).sum())
    return {
        "n_objects": n,
        "reference": ref,
        "other": other,
        "pairs": len(a),
        "reference_mean": float(a.mean()),
        "other_mean": float(b.mean()),
        "reduction_pct": float(100.0 * (1.0 - a.mean() / b.mean())),
        "ci_low_pct": float(np.percentile(boot, 2.5)),
        "ci_high_pct": float(np.percentile(boot, 97.5)),
        "wins": wins,
        "ties": int((np.abs(diff) <= TIE).sum()),
        "losses": losses,
        "sign_p": sign_test(wins, losses),
    }


def sign_test(wins: int, losses: int) -> float:
    """Two-sided exact sign test: P(a split at least this uneven | no difference)."""
    n = wins + losses
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, k) for k in range(min(wins, losses) + 1)) / 2**n
    return min(1.0, 2 * tail)


def schedule_comparison(
    rows: Sequence[dict[str, Any]], reference: str = "async", other: str = "sync", key: str = "makespan"
) -> list[dict[str, Any]]:
    """Compare two schedules for each policy, per N, on the instances both solved.

    The same pairing as :func:`paired_comparison`, with the schedules in the place of
    the policies: for each policy, its episodes under ``reference`` against its episodes
    under ``other`` on the same instances.

    Args:
        rows: Per-episode rows of benches on the same instances (``schedule``, ``policy``,
            ``n_objects``, ``episode``, ``success`` and ``key``).
        reference: The schedule compared against ``other``.
        other: The schedule it is compared against.
        key: The measure compared (lower is better).

    Returns:
        :func:`paired_comparison`'s dicts (``reference`` and ``other`` are the schedules)
        with the ``policy`` compared, policy by policy in row order; [] unless some
        policy has episodes under both schedules.
    """
    out = []
    for policy in dict.fromkeys(r["policy"] for r in rows):
        mine = [{**r, "policy": r["schedule"]} for r in rows if r["policy"] == policy]
        mine = [r for r in mine if r["policy"] in (reference, other)]
        if {r["policy"] for r in mine} == {reference, other}:
            out += [{"policy": policy, **c} for c in paired_comparison(mine, reference, key)]
    return out


def paired_markdown(comparison: Sequence[dict[str, Any]], key: str = "makespan") -> str:
    """A Markdown table of :func:`paired_comparison` ("" when there is nothing to pair)."""
    if not comparison:
        return ""
    ref = comparison[0]["reference"]
    return _markdown(comparison, f"### Paired {key}: {ref} against each policy, same instances", "other", "other")


def schedule_markdown(comparison: Sequence[dict[str, Any]], key: str = "makespan") -> str:
    """A Markdown table of :func:`schedule_comparison` ("" when there is nothing to pair)."""
    if not comparison:
        return ""
    ref, other = comparison[0]["reference"], comparison[0]["other"]
    title = f"### Paired {key}: {ref} against {other} schedule, each policy, same instances"
    return _markdown(comparison, title, "policy", other)


def _markdown(comparison: Sequence[dict[str, Any]], title: str, column: str, other: str) -> str:
    """The table of a comparison whose rows are told apart by ``column`` (the other policy, or the policy)."""
    ref = comparison[0]["reference"]
    lines = [
        title,
        "",
        f"Reduction = 1 - mean({ref}) / mean({other}) over instances both solved; 95 % CI by "
        "paired bootstrap; wins/ties/losses count instances where "
        f"{ref} is faster / equal / slower; p: two-sided sign test on wins against losses.",
        "",
        f"| N | {column} | pairs | {ref} (s) | {other} (s) | reduction (%) | 95 % CI (%) | wins/ties/losses | p |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for c in comparison:
        lines.append(
            f"| {c['n_objects']} | {c[column]} | {c['pairs']} | {c['reference_mean']:.2f} | {c['other_mean']:.2f} | "
            f"{c['reduction_pct']:.1f} | [{c['ci_low_pct']:.1f}, {c['ci_high_pct']:.1f}] | "
            f"{c['wins']}/{c['ties']}/{c['losses']} | {c['sign_p']:.3g} |"
        )
    return "\n".join(lines) + "\n"
