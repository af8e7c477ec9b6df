"""Compiled HDF5 Fletcher-32 checksums of the chunks of a byte stream (gather form, race-free).

Fletcher's checksum (J. G. Fletcher 1982, IEEE Transactions on Communications 30, 247) as HDF5's
filter computes it (``H5_checksum_fletcher32`` in HDF5's H5checksum.c): the chunk is read as
big-endian 16-bit words w_1 .. w_n (an odd trailing byte b counts as the word b << 8) and

    sum1 = w_1 + ... + w_n,
    sum2 = sum over i of (w_1 + ... + w_i) = sum over i of (n - i + 1) w_i,

both folded to 16 bits with x -> (x & 0xffff) + (x >> 16). The fold keeps x mod 65535 and
keeps x non-zero, so each result is 0 where every word is zero and otherwise the residue
mod 65535 taken in 1 .. 65535; the checksum is (sum2 << 16) | sum1. In the second form of
sum2 the words are independent: a block of 16 * G words is summed as G rows of 32 byte
lanes with adds only (see :func:`_lane_block`), which the compiler vectorises, and the residue
is taken once per block, where HDF5's loop carries sum2 from word to word (about 1 GB/s).

Every chunk is one iteration of the ``prange`` and writes only its own checksum.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

#: Bytes per lane group: 16 words side by side, summed in 32 independent byte lanes.
LANES = 32
#: Groups per block: a lane's weighted sum stays below 2**31 (255 * G * (G + 1) / 2).
BLOCK_GROUPS = 2048
_MOD = 65535


@njit(cache=True)
def _lane_block(data, first, groups):
    """(sum1, sum2) of the 16 * ``groups`` words from byte ``first``, sum2 relative to the block.

    Byte lane p of group g is b[g, p]; r_p = sum over g of b[g, p] and c_p = sum over g of
    (groups - g) b[g, p] (the running form, adds only). Word q of a group is
    256 b[g, 2q] + b[g, 2q + 1] and has weight 16 (groups - g) - q, so
    sum1 = sum over q of W(r)_q and sum2 = 16 sum over q of W(c)_q - sum over q of q W(r)_q,
    with W(x)_q = 256 x_2q + x_2q+1.
    """
    r = np.zeros(LANES, dtype=np.int32)
    c = np.zeros(LANES, dtype=np.int32)
    # a 2D view indexed by range variables: indices the compiler knows are not negative, so
    # the loop vectorises (a computed signed index keeps it scalar, 3 times slower)
    block = data[first : first + groups * LANES].reshape(groups, LANES)
    for g in range(groups):
        for p in range(LANES):
            r[p] += np.int32(block[g, p])
            c[p] += r[p]
    s1 = 0
    s2 = 0
    for q in range(LANES // 2):
        wr = 256 * np.int64(r[2 * q]) + np.int64(r[2 * q + 1])
        wc = 256 * np.int64(c[2 * q]) + np.int64(c[2 * q + 1])
        s1 += wr
        s2 += 16 * wc - q * wr
    return s1, s2


@njit(cache=True)
def _word_sums(data, first, count):
    # plain sum and sum of j * w_j (j = 0 .. count - 1) of the words from byte `first`
    s1 = 0
    t = 0
    for j in range(count):
        w = (np.int64(data[first + 2 * j]) << 8) | np.int64(data[first + 2 * j + 1])
        s1 += w
        t += j * w
    return s1, t


@njit(cache=True)
def fletcher32(data, start, stop, length):
    """HDF5's Fletcher-32 of bytes ``data[start:stop]`` followed by zeros up to ``length``."""
    n = (length + 1) // 2
    s1 = 0
    s2 = 0
    nonzero = False
    k0 = 0  # words done; word k (from 0) has weight n - k in sum2
    pos = start
    while stop - pos >= LANES:
        groups = min(BLOCK_GROUPS, (stop - pos) // LANES)
        a, b = _lane_block(data, pos, groups)
        count = groups * LANES // 2
        s1 = (s1 + a) % _MOD
        s2 = (s2 + ((n - k0 - count) % _MOD) * (a % _MOD) + b) % _MOD
        nonzero = nonzero or a > 0
        k0 += count
        pos += groups * LANES
    count = (stop - pos) // 2
    a, t = _word_sums(data, pos, count)
    s1 = (s1 + a) % _MOD
    s2 = (s2 + ((n - k0) % _MOD) * (a % _MOD) - t % _MOD + _MOD) % _MOD
    nonzero = nonzero or a > 0
    k0 += count
    if (stop - start) % 2:
        w = np.int64(data[stop - 1]) << 8
        s1 = (s1 + w) % _MOD
        s2 = (s2 + ((n - k0) % _MOD) * w) % _MOD
        nonzero = nonzero or w > 0
    if nonzero:  # HDF5's fold gives 65535, not 0, for a non-zero multiple of 65535
        if s1 == 0:
            s1 = _MOD
        if s2 == 0:
            s2 = _MOD
    return np.uint32((s2 << 16) | s1)


@njit(cache=True, parallel=True)
def fletcher32_chunks(data, chunk_bytes):
    """Checksums of ``data`` cut in chunks of ``chunk_bytes``, the last padded with zeros."""
    nchunks = -(-data.size // chunk_bytes)
    out = np.empty(nchunks, dtype=np.uint32)
    for c in prange(nchunks):
        start = c * chunk_bytes
        out[c] = fletcher32(data, start, min(start + chunk_bytes, data.size), chunk_bytes)
    return out
