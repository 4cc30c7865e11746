"""Seeded generators for the per-frame random steps.

Every frame's RANSAC starts from its configured seed, so that a frame's result does not
depend on the frames before it. Seeding a generator (``np.random.default_rng(seed)``: hashing
the seed into PCG64's state) costs ~60 µs inside a busy frame, where its code runs on cold
caches; resetting a kept generator to that state costs ~10 µs. The compiled steps draw from
PCG64's state as six words instead (``fresh_words``; the kernels replicate numpy's draws on
them), which costs neither.
"""

from __future__ import annotations

import threading

import numpy as np

__all__ = ["fresh_generator", "fresh_words", "generator_words", "set_generator_words"]

_local = threading.local()


def fresh_generator(seed: int, purpose: str) -> np.random.Generator:
    """A generator in the state ``np.random.default_rng(seed)`` starts in.

    One generator is kept per thread, ``purpose`` and seed, and reset by each call: it is
    valid until the next call for the same purpose in the same thread (callers use it within
    one stage of one frame)."""
    cache: dict[tuple[str, int], tuple[np.random.Generator, dict]] = _thread_dict("cache")
    key = (purpose, int(seed))
    hit = cache.get(key)
    if hit is None:
        g = np.random.default_rng(seed)
        hit = cache[key] = (g, g.bit_generator.state)
    g, state = hit
    g.bit_generator.state = state
    return g


def _thread_dict(name: str) -> dict:
    """This thread's dict ``name`` (made on first use)."""
    d = getattr(_local, name, None)
    if d is None:
        d = {}
        setattr(_local, name, d)
    return d


_MASK64 = (1 << 64) - 1


def generator_words(generator: np.random.Generator) -> np.ndarray:
    """The state of a PCG64 ``generator`` as six uint64 words (state high, low, increment
    high, low, has_uint32, uinteger), as the compiled draws take it."""
    s = generator.bit_generator.state
    if s["bit_generator"] != "PCG64":
        raise ValueError(
            f"generator: the compiled steps draw as PCG64 does, not {s['bit_generator']}"
            " (use np.random.default_rng)"
        )
    st, inc = s["state"]["state"], s["state"]["inc"]
    return np.array(
        [st >> 64, st & _MASK64, inc >> 64, inc & _MASK64, s["has_uint32"], s["uinteger"]],
        dtype=np.uint64,
    )


def set_generator_words(generator: np.random.Generator, words: np.ndarray) -> None:
    """Move ``generator`` to the state ``words`` (after compiled draws from its words)."""
    w = [int(v) for v in words]
    generator.bit_generator.state = {
        "bit_generator": "PCG64",
        "state": {"state": (w[0] << 64) | w[1], "inc": (w[2] << 64) | w[3]},
        "has_uint32": w[4],
        "uinteger": w[5],
    }


def fresh_words(seed: int, purpose: str) -> np.ndarray:
    """:func:`generator_words` of the state ``np.random.default_rng(seed)`` starts in: a new
    array (the compiled draws move it), from words kept per seed and ``purpose``."""
    words: dict[tuple[str, int], np.ndarray] = _thread_dict("words")
    key = (purpose, int(seed))
    hit = words.get(key)
    if hit is None:
        hit = words[key] = generator_words(np.random.default_rng(seed))
    return hit.copy()
