"""Suite-wide settings.

BLAS thread pools are limited to one thread: on the 2-core CI machine small matrix products
were two orders of magnitude slower with two OpenBLAS threads competing with the other
pytest work.
"""

from __future__ import annotations

import os
import sys

import pytest

for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

try:  # numpy may already be imported by a plugin, in which case the variables are too late
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
except ImportError:  # pragma: no cover - threadpoolctl is optional
    pass


@pytest.fixture
def without_matplotlib(monkeypatch: pytest.MonkeyPatch) -> None:
    """Simulate an install without the [render] extra: every import of matplotlib fails as
    for a missing package (a None entry in sys.modules makes the import raise ImportError)."""
    for name in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "matplotlib", None)
