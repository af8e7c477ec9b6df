"""The two-fluid drag's transposed partner lists, against a direct construction."""

from __future__ import annotations

import numpy as np
import pytest

from ashfall.physics.dust import _two_fluid_kernels as kernels

GAS, DUST = kernels.GAS, kernels.DUST


def _gas_rows(rng, n):
    """Random gas rows with dust partners, laid out as the drag lays them out: row j has
    room from pair_start[j] on (none for dust rows), its partners up to pair_end[j]."""
    phase = rng.choice([GAS, DUST], n, p=[0.6, 0.4]).astype(np.int8)
    dust = np.flatnonzero(phase == DUST)
    partners = []
    room = np.zeros(n, dtype=np.int64)
    for j in range(n):
        if phase[j] == GAS:
            k = rng.integers(0, 12)
            partners.append(np.sort(rng.choice(dust, size=k, replace=False)))
            room[j] = k + rng.integers(0, 3)
        else:
            partners.append(np.zeros(0, dtype=np.int64))
    pair_start = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(room, out=pair_start[1:])
    total = int(pair_start[-1])
    pair_indices = np.full(2 * total, -1, dtype=np.int32)
    pair_end = np.full(n, -7, dtype=np.int64)
    for j in range(n):
        if phase[j] == GAS:
            pair_indices[pair_start[j] : pair_start[j] + partners[j].size] = partners[j]
            pair_end[j] = pair_start[j] + partners[j].size
    return phase, pair_start, pair_end, pair_indices, partners, total


@pytest.mark.parametrize("ntasks", [1, 2, 3, 8])
def test_transposed_rows_are_the_gas_rows_that_list_each_dust_particle(ntasks):
    rng = np.random.default_rng(ntasks)
    n = 700
    phase, pair_start, pair_end, pair_indices, partners, total = _gas_rows(rng, n)
    gas_start, gas_end = pair_start[:n].copy(), pair_end.copy()
    kernels.transpose_partners_tasks(phase, pair_start, pair_end, pair_indices, total, ntasks)
    cursor = total
    for i in range(n):
        if phase[i] == DUST:
            expected = [j for j in range(n) if phase[j] == GAS and i in partners[j]]
            assert pair_start[i] == cursor
            np.testing.assert_array_equal(
                pair_indices[pair_start[i] : pair_end[i]], expected, err_msg=f"dust {i}"
            )
            cursor = pair_end[i]
        else:
            # the gas rows are left as they were
            assert pair_start[i] == gas_start[i] and pair_end[i] == gas_end[i]
            np.testing.assert_array_equal(
                pair_indices[pair_start[i] : pair_end[i]], partners[i], err_msg=f"gas {i}"
            )
    assert cursor <= 2 * total


def test_thread_count_wrapper_matches_one_task():
    rng = np.random.default_rng(99)
    arrays = _gas_rows(rng, 400)
    one = [a.copy() for a in arrays[:4]]
    kernels.transpose_partners_tasks(*one, arrays[5], 1)
    many = [a.copy() for a in arrays[:4]]
    kernels.transpose_partners(*many, arrays[5])
    for a, b in zip(one, many, strict=True):
        np.testing.assert_array_equal(a, b)
