"""Per-case random generators, built for a whole batch at once (docs/architecture.md#seeding).

Every case and random stream has its own PCG64 generator seeded by
``SeedSequence(root_seed, spawn_key=(case_id, stream_index))``, so a case's draws depend on
its own identity only, never on the batch it is flown in. Building one ``SeedSequence`` and
one ``PCG64`` per case and stream costs ~33 µs in numpy; a 2,500-case chunk of the
``mad-highlands`` campaign needs 22 streams, i.e. ~1.8 s before a single step is flown.

:func:`spawned_generators` gives bitwise the same generators. The SeedSequence entropy pool
and the four 64-bit seed words PCG64 asks of it are the same 32-bit hash for every case, so
they are computed with numpy for all cases at once. Each generator then takes its seed words
from a :class:`PoolWords` object (an ``ISeedSequence``, the interface numpy's bit generators
accept for seeding), which costs ~3 µs.

Where a case needs a single uniform draw from its stream (a dispersed input's uniform,
truncated-normal or choice draw), :func:`spawned_uniforms` gives it without building the
generators: PCG64 is O'Neill's 128-bit linear congruential generator with the XSL-RR output
(M. E. O'Neill, "PCG: A family of simple fast space-efficient statistically good algorithms
for random number generation", HMC-CS-2014-0905, 2014; numpy's ``PCG64`` documentation), so
its seeding (``state = 0``, ``inc = 2·initseq + 1``, one step, ``state += initstate``, one
step) and its first output are a few 128-bit multiplications done for all cases at once in
64-bit halves, and ``Generator.random`` is the output's top 53 bits times 2⁻⁵³.

The hash is numpy's ``SeedSequence`` (O'Neill's ``seed_seq_fe`` design; numpy's
``numpy/random/bit_generator.pyx``, ``mix_entropy`` and ``generate_state``). The tests
(``tests/test_seeding.py``) compare it word for word with ``np.random.SeedSequence`` on
edge cases: seed 0, seeds of several words, case 0 and stream index 0. Case ids of 2**32 or
more take numpy's own ``SeedSequence``, because their spawn key has a different length.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import cast

import numpy as np
from numpy.random.bit_generator import ISeedSequence
from numpy.typing import ArrayLike, DTypeLike, NDArray

U32 = NDArray[np.uint32]

# numpy's SeedSequence constants (bit_generator.pyx)
_INIT_A = 0x43B0D7E5
_MULT_A = 0x931E8875
_INIT_B = 0x8B51F9DD
_MULT_B = 0x58F38DED
_MIX_MULT_L = 0xCA01F9DD
_MIX_MULT_R = 0x4973F715
_XSHIFT = 16
_POOL_SIZE = 4
_MASK32 = 0xFFFFFFFF


class PoolWords(ISeedSequence):
    """A seed source holding precomputed ``generate_state(4, uint64)`` words: what a PCG64
    reads from its ``SeedSequence`` at construction, and all it reads."""

    __slots__ = ("_words",)

    def __init__(self, words: NDArray[np.uint64]):
        self._words = words

    def generate_state(self, n_words: int, dtype: DTypeLike = np.uint32
                       ) -> NDArray[np.uint64]:
        if n_words != 4 or np.dtype(dtype) != np.dtype(np.uint64):
            raise ValueError("PoolWords holds the 4 uint64 words of a PCG64 seed only")
        return self._words.copy()


def _words_of(n: int) -> list[int]:
    """A non-negative integer as little-endian 32-bit words (numpy's ``_int_to_uint32_array``;
    0 is one word)."""
    if n < 0:
        raise ValueError("seeds must be non-negative")
    out = []
    while True:
        out.append(n & _MASK32)
        n >>= 32
        if n == 0:
            return out


class _HashConst:
    """The running multiplier of SeedSequence's ``hashmix`` (the same for every case)."""

    def __init__(self, init: int):
        self.value = init

    def hashmix(self, value: U32) -> U32:
        value = value ^ np.uint32(self.value)
        self.value = (self.value * _MULT_A) & _MASK32
        value = value * np.uint32(self.value)
        return value ^ (value >> np.uint32(_XSHIFT))


def _mix(x: U32, y: U32) -> U32:
    r = np.uint32(_MIX_MULT_L) * x - np.uint32(_MIX_MULT_R) * y
    return r ^ (r >> np.uint32(_XSHIFT))


def _pools(entropy: Sequence[U32]) -> list[U32]:
    """SeedSequence's ``mix_entropy``: the four pool words of every case, from its entropy
    words (each ``(n_cases,)``)."""
    hc = _HashConst(_INIT_A)
    zero = np.zeros_like(entropy[0])
    pool = [hc.hashmix(entropy[i] if i < len(entropy) else zero) for i in range(_POOL_SIZE)]
    for i_src in range(_POOL_SIZE):
        for i_dst in range(_POOL_SIZE):
            if i_src != i_dst:
                pool[i_dst] = _mix(pool[i_dst], hc.hashmix(pool[i_src]))
    for i_src in range(_POOL_SIZE, len(entropy)):
        for i_dst in range(_POOL_SIZE):
            pool[i_dst] = _mix(pool[i_dst], hc.hashmix(entropy[i_src]))
    return pool


def _seed_words(pool: list[U32]) -> NDArray[np.uint64]:
    """SeedSequence's ``generate_state(4, uint64)`` of every case: ``(n_cases, 4)``."""
    hash_const = _INIT_B
    halves = []
    for i in range(8):
        v = pool[i % _POOL_SIZE] ^ np.uint32(hash_const)
        hash_const = (hash_const * _MULT_B) & _MASK32
        v = v * np.uint32(hash_const)
        halves.append((v ^ (v >> np.uint32(_XSHIFT))).astype(np.uint64))
    return np.stack([halves[2 * k] | (halves[2 * k + 1] << np.uint64(32)) for k in range(4)],
                    axis=1)


def _one_word_ids(ids: NDArray[np.int64]) -> bool:
    """Whether every case id is one 32-bit spawn-key word (what the batch hash assumes)."""
    return not ids.size or (int(ids.min()) >= 0 and int(ids.max()) <= _MASK32)


def spawned_seed_words(root_seed: int, case_ids: ArrayLike, index: int) -> NDArray[np.uint64]:
    """``SeedSequence(root_seed, spawn_key=(case_id, index)).generate_state(4, np.uint64)``
    for every case (``(n, 4)``); case ids must lie in ``[0, 2**32)``."""
    ids = np.atleast_1d(np.asarray(case_ids, dtype=np.int64))
    if not _one_word_ids(ids):
        raise ValueError("case ids must lie in [0, 2**32) for the batch seeding")
    run = _words_of(int(root_seed))
    run += [0] * max(0, _POOL_SIZE - len(run))  # padded to the pool: a spawn key follows
    n = ids.size
    entropy = [np.full(n, w, dtype=np.uint32) for w in run]
    entropy += [ids.astype(np.uint32)]
    entropy += [np.full(n, w, dtype=np.uint32) for w in _words_of(int(index))]
    with np.errstate(over="ignore"):
        return _seed_words(_pools(entropy))


def spawned_generators(root_seed: int, case_ids: ArrayLike, index: int
                       ) -> list[np.random.Generator]:
    """One PCG64 generator per case, bitwise that of
    ``Generator(PCG64(SeedSequence(root_seed, spawn_key=(case_id, index))))``."""
    ids = np.atleast_1d(np.asarray(case_ids, dtype=np.int64))
    if not _one_word_ids(ids):
        return [np.random.Generator(np.random.PCG64(
            np.random.SeedSequence(int(root_seed), spawn_key=(int(i), int(index)))))
            for i in ids]
    words = spawned_seed_words(root_seed, ids, index)
    # numpy's bit generators take any ISeedSequence (its documented seeding interface); the
    # type stubs name SeedSequence only
    return [np.random.Generator(np.random.PCG64(cast(np.random.SeedSequence, PoolWords(w))))
            for w in words]


U64 = NDArray[np.uint64]
_M32 = np.uint64(_MASK32)
# PCG64's 128-bit LCG multiplier (O'Neill 2014, PCG_DEFAULT_MULTIPLIER_128), in 64-bit halves
_PCG_MULT_HI = np.uint64(0x2360ED051FC65DA4)
_PCG_MULT_LO = np.uint64(0x4385DF649FCCF645)


def _mulhi64(a: U64, b: U64 | np.uint64) -> U64:
    """The high 64 bits of the 128-bit products ``a·b``, from 32-bit halves."""
    s32 = np.uint64(32)
    a0, a1, b0, b1 = a & _M32, a >> s32, b & _M32, b >> s32
    p01, p10 = a0 * b1, a1 * b0
    mid = ((a0 * b0) >> s32) + (p01 & _M32) + (p10 & _M32)
    return a1 * b1 + (p01 >> s32) + (p10 >> s32) + (mid >> s32)


def _add128(a_hi: U64, a_lo: U64, b_hi: U64, b_lo: U64) -> tuple[U64, U64]:
    """``a + b`` modulo 2¹²⁸ of 128-bit numbers held as ``(hi, lo)``."""
    lo = a_lo + b_lo
    return a_hi + b_hi + (lo < a_lo).astype(np.uint64), lo


def _pcg_step(hi: U64, lo: U64, inc_hi: U64, inc_lo: U64) -> tuple[U64, U64]:
    """One LCG step ``state·M + inc`` modulo 2¹²⁸ of 128-bit states held as ``(hi, lo)``."""
    m_hi = _mulhi64(lo, _PCG_MULT_LO) + lo * _PCG_MULT_HI + hi * _PCG_MULT_LO
    return _add128(m_hi, lo * _PCG_MULT_LO, inc_hi, inc_lo)


def spawned_uniforms(root_seed: int, case_ids: ArrayLike, index: int) -> NDArray[np.float64]:
    """The first ``random()`` draw of every case's generator: bitwise
    ``[g.random() for g in spawned_generators(root_seed, case_ids, index)]``, without the
    generators (~0.1 µs per case instead of ~8)."""
    ids = np.atleast_1d(np.asarray(case_ids, dtype=np.int64))
    if not _one_word_ids(ids):
        return np.array([g.random() for g in spawned_generators(root_seed, ids, index)],
                        dtype=float)
    w = spawned_seed_words(root_seed, ids, index)
    one = np.uint64(1)
    with np.errstate(over="ignore"):
        # inc = (initseq << 1) | 1 with initseq = (w2, w3); initstate = (w0, w1)
        inc_hi = (w[:, 2] << one) | (w[:, 3] >> np.uint64(63))
        inc_lo = (w[:, 3] << one) | one
        # state 0, one step (= inc), plus initstate, one step; then the draw's own step
        hi, lo = _add128(inc_hi, inc_lo, w[:, 0], w[:, 1])
        for _ in range(2):
            hi, lo = _pcg_step(hi, lo, inc_hi, inc_lo)
        # XSL-RR: (hi ^ lo) rotated right by the top 6 bits of hi
        x = hi ^ lo
        rot = hi >> np.uint64(58)
        out = (x >> rot) | (x << ((np.uint64(64) - rot) & np.uint64(63)))
    return (out >> np.uint64(11)).astype(np.float64) * (1.0 / 9007199254740992.0)


__all__ = ["PoolWords", "spawned_generators", "spawned_seed_words", "spawned_uniforms"]
