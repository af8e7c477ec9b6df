"""Hand-made Fletcher-32 chunks equal HDF5's own, byte for byte, and HDF5 verifies them."""

from __future__ import annotations

import io

import h5py
import numpy as np
import pytest

from ashfall.io._checksum_kernels import fletcher32_chunks
from ashfall.io.snapshot import _create

#: Byte lengths checked against the literal HDF5 loop: odd and even, below and above a lane
#: group (32 bytes), a block (65536 bytes) and HDF5's 360-word fold interval.
LENGTHS = (1, 2, 3, 31, 32, 33, 719, 720, 721, 65535, 65536, 65537, 200_003)


def _hdf5_loop(data: bytes) -> int:
    """HDF5's H5_checksum_fletcher32, statement for statement (H5checksum.c)."""
    words = len(data) // 2
    sum1 = sum2 = 0
    i = 0
    while words:
        tlen = min(words, 360)
        words -= tlen
        for _ in range(tlen):
            sum1 += (data[i] << 8) | data[i + 1]
            i += 2
            sum2 += sum1
        sum1 = (sum1 & 0xFFFF) + (sum1 >> 16)
        sum2 = (sum2 & 0xFFFF) + (sum2 >> 16)
    if len(data) % 2:
        sum1 += data[i] << 8
        sum2 += sum1
        sum1 = (sum1 & 0xFFFF) + (sum1 >> 16)
        sum2 = (sum2 & 0xFFFF) + (sum2 >> 16)
    sum1 = (sum1 & 0xFFFF) + (sum1 >> 16)
    sum2 = (sum2 & 0xFFFF) + (sum2 >> 16)
    return (sum2 << 16) | sum1


@pytest.mark.parametrize("fill", ["random", "zeros", "ones"])
def test_kernel_equals_the_hdf5_loop(fill):
    rng = np.random.default_rng(3)
    for length in LENGTHS:
        if fill == "random":
            data = rng.integers(0, 256, length, dtype=np.uint8)
        else:  # all 0xff: every sum a multiple of 65535, where the fold gives 0xffff, not 0
            data = np.full(length, 0 if fill == "zeros" else 0xFF, dtype=np.uint8)
        # one chunk of the whole array, and the array cut in three padded chunks
        for chunk in (length, -(-length // 3)):
            got = fletcher32_chunks(data, chunk)
            padded = np.zeros(len(got) * chunk, dtype=np.uint8)
            padded[:length] = data
            want = [
                _hdf5_loop(padded[c * chunk : (c + 1) * chunk].tobytes()) for c in range(len(got))
            ]
            assert [int(x) for x in got] == want, (fill, length, chunk)


#: Every dtype and shape the snapshot writer stores, sized to give several chunks, a padded
#: last chunk and (int8 with an odd row count per chunk) an odd byte count.
CASES = {
    "f8_vector": lambda rng: rng.random((400_001, 3)),
    "f8": lambda rng: rng.random(300_001),
    "i8": lambda rng: rng.integers(-(2**62), 2**62, 200_001),
    "u8_ids": lambda rng: np.arange(150_001, dtype=np.uint64),
    "i1_ptype": lambda rng: rng.integers(0, 4, 2_100_001).astype(np.int8),
    "i1_small": lambda rng: np.array([0, 1, 3], dtype=np.int8),
    "f4": lambda rng: np.ones(3, dtype=np.float32),
    "f8_one": lambda rng: np.array([2.5]),
}


def test_chunks_equal_hdf5s_and_are_verified_on_read():
    rng = np.random.default_rng(4)
    ours, theirs = io.BytesIO(), io.BytesIO()
    odd = 0
    with h5py.File(ours, "w") as fa, h5py.File(theirs, "w") as fb:
        for name, make in CASES.items():
            data = make(rng)
            dset = _create(fa, name, data)
            assert dset.fletcher32 and dset.chunks is not None, name
            ref = fb.create_dataset(name, data=data, chunks=dset.chunks, fletcher32=True)
            nchunks = dset.id.get_num_chunks()
            assert nchunks == ref.id.get_num_chunks(), name
            for i in range(nchunks):
                offset = dset.id.get_chunk_info(i).chunk_offset
                mask, raw = dset.id.read_direct_chunk(offset)
                assert mask == 0, name
                assert raw == ref.id.read_direct_chunk(offset)[1], (name, i)
                odd += len(raw) % 2
            np.testing.assert_array_equal(dset[()], data, err_msg=name)
    print(f"chunks of odd length (checksum + odd byte count): {odd}")
    assert odd > 0  # the odd trailing byte is exercised


def test_flipped_bit_is_found_by_hdf5(tmp_path):
    path = tmp_path / "x.hdf5"
    data = np.random.default_rng(5).random((300_000, 3))
    with h5py.File(path, "w") as f:
        dset = _create(f, "d", data)
        offsets = [dset.id.get_chunk_info(i).byte_offset for i in range(dset.id.get_num_chunks())]
    assert len(offsets) > 1
    raw = bytearray(path.read_bytes())
    raw[offsets[-1] + 17] ^= 0x04
    path.write_bytes(bytes(raw))
    with h5py.File(path, "r") as f, pytest.raises(OSError):
        f["d"][()]


def test_reader_verifies_checksums_itself_and_leaves_damage_to_hdf5(tmp_path):
    from ashfall.io.snapshot import SnapshotError, _read, _read_checksummed

    path = tmp_path / "x.hdf5"
    rng = np.random.default_rng(6)
    cases = {name: make(rng) for name, make in CASES.items()}
    with h5py.File(path, "w") as f:
        for name, data in cases.items():
            _create(f, name, data)
        # another writer's layout: chunks that cut rows, read by HDF5 itself
        f.create_dataset("other", data=cases["f8_vector"], chunks=(1000, 1), fletcher32=True)
        offset = f["f8_vector"].id.get_chunk_info(2).byte_offset
    with h5py.File(path, "r") as f:
        for name, data in cases.items():
            got = _read_checksummed(f[name])
            assert got is not None, name
            np.testing.assert_array_equal(got, data, err_msg=name)
            assert got.dtype == data.dtype and got.shape == data.shape, name
        assert _read_checksummed(f["other"]) is None
        np.testing.assert_array_equal(_read(f["other"]), cases["f8_vector"])
    raw = bytearray(path.read_bytes())
    raw[offset + 5] ^= 0x01
    path.write_bytes(bytes(raw))
    with h5py.File(path, "r") as f:
        assert _read_checksummed(f["f8_vector"]) is None
        with pytest.raises(SnapshotError, match="Fletcher-32 checksum"):
            _read(f["f8_vector"])
        np.testing.assert_array_equal(_read(f["f8"]), cases["f8"])
