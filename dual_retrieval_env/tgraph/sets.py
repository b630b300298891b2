"""Object sets as bit masks: the one representation of "which objects" in the T-graph core.

Object k is bit k. On the Python side a set is an ``int`` (any number of objects);
the compiled kernels (:mod:`~dual_retrieval_env.tgraph.kernels`) take it as
``W = ceil(N / 64)`` ``uint64`` words, least significant first (word w holds objects
64 w to 64 w + 63), so one word up to N = 64. Pure numpy and Python ints.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

__all__ = ["count", "from_bools", "from_indices", "from_words", "members", "pack", "to_bools", "to_words", "words"]

#: Bits per word.
WORD = 64


def words(n: int) -> int:
    """Words per set of ``n`` objects (at least one)."""
    return max(1, -(-n // WORD))


def from_indices(indices: Iterable[int]) -> int:
    """The set of the given object indices."""
    out = 0
    for k in indices:
        out |= 1 << k
    return out


def from_bools(flags: np.ndarray) -> int:
    """The set of the True entries of a 1-D bool array."""
    return int.from_bytes(np.packbits(np.asarray(flags, dtype=bool), bitorder="little").tobytes(), "little")


def to_bools(mask: int, n: int) -> np.ndarray:
    """(n,) bool: membership of objects 0..n-1."""
    raw = np.frombuffer(mask.to_bytes(8 * words(n), "little"), dtype=np.uint8)
    return np.unpackbits(raw, bitorder="little")[:n].astype(bool)


def members(mask: int) -> list[int]:
    """The objects of a set, ascending."""
    out = []
    while mask:
        low = mask & -mask
        out.append(low.bit_length() - 1)
        mask ^= low
    return out


def count(mask: int) -> int:
    """How many objects a set holds."""
    return mask.bit_count()


def to_words(mask: int, w: int) -> np.ndarray:
    """(w,) uint64: a set as the kernels take it."""
    if w == 1:
        return np.array([mask], dtype=np.uint64)
    return np.frombuffer(mask.to_bytes(8 * w, "little"), dtype="<u8").astype(np.uint64)


def stack_words(masks: Sequence[int], w: int) -> np.ndarray:
    """(len(masks), w) uint64: several sets as the kernels take them, one row each."""
    if w == 1:  # each set is its one word
        return np.array(masks, dtype=np.uint64).reshape(len(masks), 1)
    return np.array([to_words(m, w) for m in masks]).reshape(len(masks), w)


def from_words(packed: np.ndarray) -> int:
    """The set of (w,) uint64 words (:func:`to_words`'s inverse)."""
    if len(packed) == 1:
        return int(packed[0])
    return int.from_bytes(np.ascontiguousarray(packed, dtype="<u8").tobytes(), "little")


def pack(flags: np.ndarray) -> np.ndarray:
    """(..., W) uint64: each row of a (..., N) bool array as a set in words."""
    flags = np.asarray(flags, dtype=bool)
    w = words(flags.shape[-1])
    packed = np.packbits(flags, axis=-1, bitorder="little")  # (..., ceil(N / 8)) bytes, object 0 first
    if packed.shape[-1] != 8 * w:  # pad each row to whole words
        padded = np.zeros(flags.shape[:-1] + (8 * w,), dtype=np.uint8)
        padded[..., : packed.shape[-1]] = packed
        packed = padded
    return np.ascontiguousarray(packed).view("<u8").astype(np.uint64, copy=False).reshape(flags.shape[:-1] + (w,))
