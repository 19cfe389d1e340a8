"""A bank of K packed surfaces, for batches whose rows roll on different surfaces.

The kernels of a model take one packed surface (``CompiledModel.pack``). A bank is the
``(K, P)`` stack of K of them (:func:`stack_packed`: row ``k`` the packed surface ``k``,
zero-padded to the longest; every model's ``unpack`` reads the lengths from the header, so
the padding is never read). A bank kernel groups the rows of a batch by surface
(:func:`group_rows`, a counting sort), gathers each group into contiguous scratch and calls
the one-surface kernels on it (``rolling_env.envs.kernels.bank_advance``), so every row
gets exactly the numbers of a one-surface call on its surface.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from rolling_env.kinematics.compiled_surface import kernel

FloatArray = NDArray[np.float64]
IndexArray = NDArray[np.int64]


def stack_packed(packed: Sequence[FloatArray]) -> FloatArray:
    """Packed surfaces (1-D, any lengths) as one C-contiguous (K, P_max) bank, zero-padded."""
    width = max(p.shape[0] for p in packed)
    bank = np.zeros((len(packed), width))
    for k, p in enumerate(packed):
        bank[k, : p.shape[0]] = p
    return bank


@kernel
def group_rows(index: IndexArray, n_surfaces: int) -> tuple[IndexArray, IndexArray]:
    """Rows grouped by surface: ``order`` (B,) lists the rows of surface 0, then 1, ...
    (each group in row order) and rows ``order[starts[k]:starts[k + 1]]`` are on surface
    ``k``; ``starts`` (K + 1,). Indices must lie in [0, K) (the caller's contract)."""
    starts = np.zeros(n_surfaces + 1, dtype=np.int64)
    for b in range(index.shape[0]):
        starts[index[b] + 1] += 1
    for k in range(n_surfaces):
        starts[k + 1] += starts[k]
    fill = starts[:-1].copy()
    order = np.empty(index.shape[0], dtype=np.int64)
    for b in range(index.shape[0]):
        k = index[b]
        order[fill[k]] = b
        fill[k] += 1
    return order, starts
