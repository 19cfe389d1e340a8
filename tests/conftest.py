"""Suite-wide settings.

BLAS thread pools are limited to one thread: on the 2-core CI machine small matrix products
were two orders of magnitude slower with two OpenBLAS threads competing with the other
pytest work.
"""

from __future__ import annotations

import os
import sys
import warnings
from typing import Any, NamedTuple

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


class FittedEgg(NamedTuple):
    """The built-in egg (20k points), its :func:`~rolling_env.geometry.caps.fit_atlas_charts`
    fit, the :func:`~rolling_env.geometry.fitted_atlas.plan_atlas` plan ``(tube, plans)`` and
    the blended atlas :func:`~rolling_env.geometry.fitted_atlas.atlas_from_fit` of that plan."""

    obj: Any
    fit: Any
    plan: tuple[Any, list[Any]]
    atlas: Any


@pytest.fixture(scope="session")
def fitted_egg() -> FittedEgg:
    """The fitted egg and its blended atlas, built once for the suite (tests/geometry/
    test_blended_cap.py, tests/kinematics/test_fitted_atlas_rolling.py and
    test_blended_kind.py; about 10 s)."""
    from rolling_env.geometry.caps import fit_atlas_charts
    from rolling_env.geometry.fitted_atlas import atlas_from_fit, plan_atlas
    from rolling_env.geometry.objects import builtin_object

    obj = builtin_object("egg", n_points=20_000)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = fit_atlas_charts(obj.points, source="egg")
    plan = plan_atlas(fit)
    return FittedEgg(obj, fit, plan, atlas_from_fit(fit, plan=plan))
