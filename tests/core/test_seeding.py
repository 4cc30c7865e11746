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


def test_generator_words_round_trip_and_fresh_words_start_afresh():
    from palletpose.core.seeding import fresh_words, generator_words, set_generator_words

    g = np.random.default_rng(7)
    g.integers(0, 100, 3)  # a draw of 32 bits leaves half an output buffered
    words = generator_words(g)
    assert words.dtype == np.uint64 and words.shape == (6,) and words[4] == 1
    h = np.random.default_rng(0)
    set_generator_words(h, words)
    assert h.integers(0, 1 << 40, 6).tolist() == g.integers(0, 1 << 40, 6).tolist()
    w = fresh_words(7, "test")
    w[:] = 0  # the caller's copy: the next call starts from the seed's state again
    assert np.array_equal(fresh_words(7, "test"), generator_words(np.random.default_rng(7)))


def test_generator_words_name_a_generator_that_is_not_pcg64():
    import pytest

    from palletpose.core.seeding import generator_words

    with pytest.raises(ValueError, match="not MT19937"):
        generator_words(np.random.Generator(np.random.MT19937(0)))
