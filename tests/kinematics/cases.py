"""Test surfaces: each as a FourierSurface and as an independent symbolic 3-D surface."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from rolling_env.surfaces import FourierSurface

from .rigid_body_reference import ReferenceSurface, u_sym

LENGTH = 0.17  # m, a carrot-sized skeleton


@dataclass(frozen=True)
class Case:
    """A prism of section ``R(u) = a0 + sum a_i sin(iu) + b_i cos(iu)`` in both models."""

    name: str
    a0: float
    a: tuple[float, ...]
    b: tuple[float, ...]
    sphere_radius: float

    @property
    def surface(self) -> FourierSurface:
        return FourierSurface.extrusion(self.a0, a=self.a, b=self.b, length=LENGTH)

    @property
    def reference(self) -> ReferenceSurface:
        radius = (
            self.a0
            + sum(c * sp.sin((i + 1) * u_sym) for i, c in enumerate(self.a))
            + sum(c * sp.cos((i + 1) * u_sym) for i, c in enumerate(self.b))
        )
        return ReferenceSurface.extrusion(radius, LENGTH / np.pi)


CYLINDER = Case("cylinder", 0.015, (), (), 0.01)
CONVEX = Case("convex", 0.02, (0.002, 0.001), (0.001, -0.0015), 0.01)
# R = 0.02 + 0.007 cos 2u is concave around u = +-pi/2 (curvature radius ~ 9.6 mm there).
PEANUT = Case("peanut", 0.02, (0.0, 0.0, 0.0005), (0.0, 0.007), 0.004)
CASES = (CYLINDER, CONVEX, PEANUT)
