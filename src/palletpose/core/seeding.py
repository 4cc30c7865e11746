"""Seeded generators for the per-frame random steps.

Every frame's RANSAC starts from its configured seed, so that a frame's result does not
depend on the frames before it. Seeding a generator (``np.random.default_rng(seed)``: hashing
the seed into PCG64's state) costs ~60 µs inside a busy frame, where its code runs on cold
caches; resetting a kept generator to that state costs ~10 µs.
"""

from __future__ import annotations

import threading

import numpy as np

__all__ = ["fresh_generator"]

_local = threading.local()


def fresh_generator(seed: int, purpose: str) -> np.random.Generator:
    """A generator in the state ``np.random.default_rng(seed)`` starts in.

    One generator is kept per thread, ``purpose`` and seed, and reset by each call: it is
    valid until the next call for the same purpose in the same thread (callers use it within
    one stage of one frame)."""
    cache: dict[tuple[str, int], tuple[np.random.Generator, dict]] | None
    cache = getattr(_local, "cache", None)
    if cache is None:
        cache = _local.cache = {}
    key = (purpose, int(seed))
    hit = cache.get(key)
    if hit is None:
        g = np.random.default_rng(seed)
        hit = cache[key] = (g, g.bit_generator.state)
    g, state = hit
    g.bit_generator.state = state
    return g
