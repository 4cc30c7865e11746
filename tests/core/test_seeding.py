"""Kept generators start every call where a freshly seeded one does."""

from __future__ import annotations

import threading

import numpy as np

from palletpose.core.seeding import fresh_generator


def test_each_call_starts_the_seeds_stream_again():
    for seed in (0, 1, 12345):
        want = np.random.default_rng(seed).integers(0, 1 << 30, 50)
        for _ in range(3):
            g = fresh_generator(seed, "test")
            assert np.array_equal(g.integers(0, 1 << 30, 50), want)
            g.normal(size=7)  # used further: the next call starts afresh all the same


def test_purposes_and_threads_keep_their_own():
    a = fresh_generator(3, "one")
    b = fresh_generator(3, "two")
    assert a is not b
    a.integers(0, 10, 5)
    assert np.array_equal(
        b.integers(0, 1 << 30, 5), np.random.default_rng(3).integers(0, 1 << 30, 5)
    )
    other: list[np.random.Generator] = []
    t = threading.Thread(target=lambda: other.append(fresh_generator(3, "one")))
    t.start()
    t.join()
    assert other[0] is not a
