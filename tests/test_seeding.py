"""The batch seeding (edlmc.seeding) against numpy's own SeedSequence, word for word."""

import numpy as np
import pytest

from edlmc.atmospheres.dispersion import STREAM_INDEX, case_generators
from edlmc.seeding import PoolWords, spawned_generators, spawned_seed_words, spawned_uniforms

ROOTS = (0, 1, 12345, 2**32 - 1, 2**32, 2**64 + 7, 2**127 + 3)
INDICES = (0, 1, 2**31 + 5, 2**32 - 1)


def _numpy_words(root, case_id, index):
    return np.random.SeedSequence(root, spawn_key=(case_id, index)).generate_state(4, np.uint64)


@pytest.mark.parametrize("root", ROOTS)
@pytest.mark.parametrize("index", INDICES)
def test_seed_words_match_numpy_seedsequence(root, index):
    ids = np.r_[0, 1, 2, 2**32 - 1, np.random.default_rng(root % 2**32).integers(0, 2**32, 12)]
    got = spawned_seed_words(root, ids, index)
    want = np.stack([_numpy_words(root, int(i), index) for i in ids])
    assert got.dtype == np.uint64 and got.shape == (ids.size, 4)
    np.testing.assert_array_equal(got, want)


def test_generators_draw_what_numpy_generators_draw():
    ids = [0, 5, 4_000_000_000, 2**32 + 3]  # the last one takes numpy's own path
    for g, i in zip(spawned_generators(2026, ids, 77), ids, strict=True):
        ref = np.random.Generator(np.random.PCG64(np.random.SeedSequence(2026, spawn_key=(i, 77))))
        np.testing.assert_array_equal(g.standard_normal(50), ref.standard_normal(50))
        np.testing.assert_array_equal(g.random(7), ref.random(7))


@pytest.mark.parametrize("root", ROOTS)
@pytest.mark.parametrize("index", INDICES)
def test_first_uniforms_are_numpy_generators_first_random(root, index):
    # the vectorised PCG64 (seeding, one step, XSL-RR, 53 bits) against numpy's own
    # Generator(PCG64(SeedSequence(...))).random(), bit for bit; 2**32 + 3 takes the
    # generators' path
    ids = np.r_[0, 1, 2**31, 2**32 - 1, 2**32 + 3,
                np.random.default_rng(root % 2**32).integers(0, 2**32, 400)]
    want = np.array([np.random.Generator(np.random.PCG64(
        np.random.SeedSequence(root, spawn_key=(int(i), index)))).random() for i in ids])
    got = spawned_uniforms(root, ids, index)
    assert got.dtype == np.float64
    np.testing.assert_array_equal(got, want)


def test_each_case_has_its_own_generator_state():
    gens = spawned_generators(1, [3, 3, 4], 9)
    a, b, c = (g.random() for g in gens)
    assert a == b != c  # the same case twice draws the same; another case does not


def test_case_generators_keep_their_streams():
    ids = np.arange(6)
    got = case_generators(42, ids)
    for s, gens in got.items():
        for i, g in zip(ids, gens, strict=True):
            ref = np.random.SeedSequence(42, spawn_key=(int(i), STREAM_INDEX[s]))
            want = np.random.Generator(np.random.PCG64(ref)).standard_normal()
            assert g.standard_normal() == want


def test_pool_words_serve_pcg64_seeding_only():
    with pytest.raises(ValueError, match="PCG64 seed"):
        PoolWords(np.zeros(4, dtype=np.uint64)).generate_state(8, np.uint32)
    with pytest.raises(ValueError, match="case ids"):
        spawned_seed_words(1, [-1], 0)
