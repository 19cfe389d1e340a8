"""A bank of K packed surfaces stepped in one compiled call: each row on its own surface.

The tracked pose RK4 of a model (``CompiledModel.pose_rk4_tracked``) steps rows that share
one packed surface. :func:`bank_tracked_step` wraps it for a batch whose rows roll on
different surfaces of a bank ``(K, P)`` (row ``k`` the packed surface ``k``, zero-padded to
the longest; every model's ``unpack`` reads the lengths from the header, so the padding is
never read): the rows are grouped by surface (:func:`group_rows`, a counting sort), each
group is gathered into contiguous scratch, stepped by the model's own kernel and scattered
back. Every row thus gets exactly the numbers of a one-surface call on its surface.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numba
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


_BANK_STEPS: dict[Any, Callable[..., int]] = {}


def bank_tracked_step(tracked: Any) -> Callable[..., int]:
    """The bank version of a model's tracked pose RK4 ``tracked(poses, omega, slip, surf,
    substeps, terms, out, failed)`` (``paper_rk4.pose_rk4_tracked``'s contract):

    ``step(poses (B, 6), omega (B, 3), slip (B|1, 2), bank (K, P), index (B,), substeps,
    terms (B, N_TERMS), out (B, 6), failed (B,)) -> number of failed rows``; row ``b`` is
    stepped on the packed surface ``bank[index[b]]``. Compiled once per process and model
    (a closure over the model's kernel, which numba does not cache on disk).
    """
    step = _BANK_STEPS.get(tracked)
    if step is not None:
        return step

    @numba.njit(nogil=True, error_model="numpy")  # type: ignore[misc]
    def step_bank(
        poses: FloatArray, omega: FloatArray, slip: FloatArray, bank: FloatArray,
        index: IndexArray, substeps: int, terms: FloatArray, out: FloatArray,
        failed: NDArray[np.bool_],
    ) -> int:  # fmt: skip
        order, starts = group_rows(index, bank.shape[0])
        shared_slip = slip.shape[0] == 1
        n_terms = terms.shape[1]
        n_failed = 0
        for k in range(bank.shape[0]):
            lo, hi = starts[k], starts[k + 1]
            m = hi - lo
            if m == 0:
                continue
            # fresh C-contiguous scratch per group: the model kernel's usual array layout
            g_poses = np.empty((m, 6))
            g_omega = np.empty((m, 3))
            g_slip = np.empty((1 if shared_slip else m, 2))
            g_terms = np.empty((m, terms.shape[1]))
            g_failed = np.empty(m, dtype=np.bool_)
            # explicit column loops: a row-slice assignment per row costs a view each
            for i in range(m):
                b = order[lo + i]
                for c in range(6):
                    g_poses[i, c] = poses[b, c]
                for c in range(3):
                    g_omega[i, c] = omega[b, c]
                for c in range(n_terms):
                    g_terms[i, c] = terms[b, c]
                if not shared_slip:
                    g_slip[i, 0], g_slip[i, 1] = slip[b, 0], slip[b, 1]
            if shared_slip:
                g_slip[0, 0], g_slip[0, 1] = slip[0, 0], slip[0, 1]
            n_failed += tracked(
                g_poses, g_omega, g_slip, bank[k], substeps, g_terms, g_poses, g_failed
            )
            for i in range(m):
                b = order[lo + i]
                for c in range(6):
                    out[b, c] = g_poses[i, c]
                for c in range(n_terms):
                    terms[b, c] = g_terms[i, c]
                failed[b] = g_failed[i]
        return n_failed

    _BANK_STEPS[tracked] = step_bank
    return step_bank  # type: ignore[no-any-return]
