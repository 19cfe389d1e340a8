"""Exception hierarchy of rolling_env.

Every error the package raises on bad input derives from :class:`RollingEnvError`, so a
caller can catch the whole family at once, and from the matching built-in (``ValueError``,
``FileNotFoundError``, ``ImportError``) so generic handlers keep working. Messages name
the problem and the offending value.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # annotation only: errors must not import the geometry at runtime
    from rolling_env.geometry.fitted_surface import FittedSurface


class RollingEnvError(Exception):
    """Base class of every error raised by rolling_env."""


class MissingDependencyError(RollingEnvError, ImportError):
    """An optional dependency (e.g. open3d) cannot be imported; the message says what to install."""


# --- geometry: point cloud -> fitted surface -------------------------------------------


class GeometryError(RollingEnvError, ValueError):
    """The point cloud or an option of the geometry pipeline is unusable."""


class PointCloudError(GeometryError):
    """Empty, too small, non-finite or otherwise malformed point array."""


class DegenerateCloudError(GeometryError):
    """The cloud spans too few dimensions (collinear, coplanar) or an unusable scale."""


class PointCloudFileError(GeometryError, FileNotFoundError):
    """A file that does not exist, has an unsupported suffix or holds no points."""


class UnknownObjectError(GeometryError, KeyError):
    """A built-in object name that does not exist."""

    def __str__(self) -> str:  # KeyError would otherwise quote the message
        return str(self.args[0]) if self.args else ""


class ObjectSetError(GeometryError):
    """An object-set folder or name that cannot be read (no objects, an ambiguous object
    folder, a bad split)."""


class ObjectSetWarning(UserWarning):
    """An object of a set was left out of an env because its fit was refused (the warning
    names the object and the reason)."""


class SkeletonError(GeometryError):
    """The curve-skeleton extraction did not produce a usable path."""


class BranchingError(SkeletonError):
    """The skeleton is strongly branched; only single-path objects are supported."""


class SectionError(GeometryError):
    """A cross-section cannot be fitted (not star-shaped about its centre, too few points)."""


class SurfaceError(GeometryError):
    """An unusable surface: non-finite coefficients or a radius that is not positive."""


class AtlasError(SurfaceError):
    """An unusable atlas of charts (no charts, bad margins, duplicate names)."""


class OutsideAtlasError(AtlasError):
    """A surface point that no chart of an atlas holds (no margin above the enter margin)."""


class SurfaceFileError(GeometryError):
    """A fitted-surface .npz that is unreadable or inconsistent (the cache refits it)."""


class GeodesicDomainError(GeometryError):
    """A surface coordinate outside the chart (v out of range) or not finite."""


class MeshError(GeometryError):
    """A malformed triangle mesh, surface point or option of the mesh geodesics."""


class CompactObjectError(SkeletonError):
    """The object is not elongated (aspect ratio too low): it has no curve skeleton."""


class LoopError(SkeletonError):
    """The skeleton closes into a loop (a ring, a handle, a letter-shaped object)."""


class FitQualityError(GeometryError):
    """The fitted surface does not explain the input well enough (residual or coverage).

    The message names the measured figures, the region along the skeleton and the likely
    cause; ``quality`` holds the measurements (a :class:`rolling_env.geometry.quality.Quality`)
    and ``surface`` the rejected surface, for inspection.
    """

    def __init__(
        self, message: str, quality: object = None, surface: FittedSurface | None = None
    ) -> None:
        super().__init__(message)
        self.quality = quality
        self.surface = surface


class NotStarShapedError(FitQualityError):
    """A compact body that is not star-shaped from the best centre found (rays cross its
    surface twice or graze it: a bowl, a cup, an undercut), so no radial atlas describes it."""


class FitQualityWarning(UserWarning):
    """Warning issued instead of :class:`FitQualityError` when a fit runs with strict=False."""


class UnitsWarning(UserWarning):
    """A scan was converted to metres by ``units="auto"`` (its size says it was not metres)."""


# --- kinematics ----------------------------------------------------------------------


class KinematicsError(RollingEnvError, ValueError):
    """Invalid state, input or parameter of the rolling-contact kinematics."""


class SingularityError(KinematicsError):
    """The state is at a singularity of the model (D = 0 or a sphere-chart pole)."""


# --- environments and training -------------------------------------------------------


class EnvConfigurationError(RollingEnvError, ValueError):
    """Invalid environment argument, action, or reset option."""


class UnknownEnvArgumentError(EnvConfigurationError, TypeError):
    """A keyword argument the envs do not have. Also a ``TypeError``, as Python raises for an
    unexpected keyword: wrappers that probe optional arguments (TorchRL's ``GymEnv`` passes
    ``frameskip`` and drops it on "unexpected keyword argument 'frameskip'") rely on it."""


class DomainRandomisationError(EnvConfigurationError):
    """A domain-randomisation argument out of range: a reversed, non-positive or non-finite
    range, a sphere radius range beyond what the object fits, an unknown noise group."""


class GoalSamplingError(EnvConfigurationError):
    """No goal within ``max_goal_distance`` of the start could be sampled."""


class ConfigError(RollingEnvError, ValueError):
    """Invalid training/evaluation configuration (unknown algorithm, key or file)."""


class RunDirectoryError(ConfigError):
    """A run directory that cannot be used: a file, a finished run, or locked by another run."""


class CheckpointError(ConfigError):
    """A checkpoint, model or statistics file that is unreadable, partial or does not match."""


class UntrustedFileError(CheckpointError):
    """A file that loading would unpickle (run code from) and that nothing vouches for: no
    SHA-256 recorded at save time matches it and no explicit trust flag was given."""


class EnvMismatchError(CheckpointError):
    """A checkpoint resumed on another env id, version or observation/action space than the
    one it was trained on."""


class StatisticsFileError(CheckpointError):
    """VecNormalize statistics JSON outside its schema (a missing key, a value out of range)."""


class ArtifactWriteError(RollingEnvError, OSError):
    """A run artefact could not be written (full disk, permissions); nothing earlier is lost."""


__all__ = [
    "ArtifactWriteError",
    "AtlasError",
    "BranchingError",
    "CheckpointError",
    "CompactObjectError",
    "ConfigError",
    "DegenerateCloudError",
    "DomainRandomisationError",
    "EnvConfigurationError",
    "EnvMismatchError",
    "FitQualityError",
    "FitQualityWarning",
    "GeodesicDomainError",
    "GeometryError",
    "GoalSamplingError",
    "KinematicsError",
    "LoopError",
    "MeshError",
    "MissingDependencyError",
    "NotStarShapedError",
    "ObjectSetError",
    "ObjectSetWarning",
    "OutsideAtlasError",
    "PointCloudError",
    "PointCloudFileError",
    "RollingEnvError",
    "RunDirectoryError",
    "SectionError",
    "SingularityError",
    "SkeletonError",
    "StatisticsFileError",
    "SurfaceError",
    "SurfaceFileError",
    "UnitsWarning",
    "UnknownEnvArgumentError",
    "UnknownObjectError",
    "UntrustedFileError",
]
