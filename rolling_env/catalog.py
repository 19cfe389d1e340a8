"""Names of the built-in objects: one definition for every layer.

The geometry layer builds them (:mod:`rolling_env.geometry.objects`), the envs register an
id per name (``RollingContact-Carrot-v0``, ...) and the agents evaluate on them. This module
imports nothing, so ``import rolling_env`` stays light.
"""

from __future__ import annotations

BUILTIN_OBJECTS: tuple[str, ...] = ("carrot", "banana", "egg")
