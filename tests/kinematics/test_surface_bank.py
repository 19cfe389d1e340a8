"""The surface bank's helpers: grouping rows by surface, stacking packed surfaces."""

from __future__ import annotations

import numpy as np

from rolling_env.kinematics.compiled_surface import pack_surface, unpack
from rolling_env.kinematics.surface_bank import group_rows, stack_packed


def test_group_rows_is_a_stable_sort_by_surface() -> None:
    rng = np.random.default_rng(0)
    for k in (1, 3, 64):
        index = rng.integers(k, size=500).astype(np.int64)
        order, starts = group_rows(index, k)
        np.testing.assert_array_equal(order, np.argsort(index, kind="stable"))
        np.testing.assert_array_equal(np.diff(starts), np.bincount(index, minlength=k))
        assert starts[0] == 0 and starts[-1] == index.size


def test_stacked_rows_unpack_to_each_surface() -> None:
    """A zero-padded bank row unpacks to exactly its own (shorter) packed surface."""
    rng = np.random.default_rng(1)
    packed = []
    for sections, harmonics in ((3, 2), (7, 5), (1, 1)):
        breaks = np.linspace(0.0, 3.0, sections + 1)
        table = rng.normal(size=(sections, 4, 2 * harmonics + 1))
        packed.append(pack_surface(breaks, table, 0.05, 0.01, 0.05, (0.1, 2.9)))
    bank = stack_packed(packed)
    assert bank.flags.c_contiguous and bank.shape == (3, max(p.size for p in packed))
    for k, p in enumerate(packed):
        for got, expected in zip(unpack(bank[k]), unpack(p), strict=True):
            np.testing.assert_array_equal(got, expected)
