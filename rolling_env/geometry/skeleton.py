"""Curve skeleton of a point cloud by Laplacian-based contraction (Cao et al. 2010).

Paper Sec. II-A, Eq. 1-2. The cloud is normalised (centroid at the origin, unit RMS
radius), so every weight below is scale-free and the result moves rigidly with the input.
Contraction runs on an evenly spaced subset (voxel grid, then farthest-point sampling),
which is what makes it reliable on uniformly random, scan-like samples. Each iteration
solves the least-squares system of Eq. 2,

    [W_L L; W_H] P' = [0; W_H P]   <=>   (L^T W_L^2 L + W_H^2) P' = W_H^2 P,

with one sparse LU factorisation shared by the three coordinates. ``L`` is the strong
point-cloud Laplacian ``M0^-1 L_w`` (``L_w`` from :func:`robust_laplacian.point_cloud_laplacian`,
``M0`` its initial lumped mass), rebuilt on the contracted points at every iteration as
in Cao et al. The contraction weight starts at ``W_L = h^2`` (``h`` = mean neighbour
spacing, so ``W_L L`` is O(1) at the sampling scale, whatever the point count) and grows
by ``s_L = 3``; the attraction weights follow Cao's ``W_H,i = sqrt(A_i^0 / A_i^t)`` from
the local neighbourhood spread. Iteration stops when the points stop moving (the mean
displacement of an iteration falls below 5 % of the largest one).

The contracted points are reduced to skeleton vertices by farthest-point sampling and
connected where the input's neighbour rings connect their points; the principal path is
the longest path (diameter) of the minimum spanning tree. A compact body (the egg)
contracts to a short blob instead of a curve: this is detected and the skeleton falls back
to the principal axis of the contracted points.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.csgraph import connected_components, minimum_spanning_tree, shortest_path
from scipy.sparse.linalg import splu
from scipy.spatial import cKDTree

from rolling_env._optional import require
from rolling_env.errors import BranchingError, SkeletonError
from rolling_env.geometry.cleaning import downsample_to

FloatArray = NDArray[np.float64]

PATH_CONTRACTION = "laplacian-contraction"
PATH_PRINCIPAL_AXIS = "principal-axis-fallback"


@dataclass
class Skeleton:
    """Result of the skeleton extraction (all positions in metres, input frame).

    :param path: ordered principal-path vertices, shape (P, 3).
    :param method: :data:`PATH_CONTRACTION` or :data:`PATH_PRINCIPAL_AXIS`.
    :param contracted: contracted sub-sample, shape (S, 3).
    :param vertices: all skeleton vertices, shape (V, 3); ``edges`` (E, 2) index them.
    :param iterations: contraction iterations run.
    :param branches: lengths (metres) of the significant side branches of the graph.
    :param notes: human-readable remarks for the fit report.
    """

    path: FloatArray
    method: str
    contracted: FloatArray
    vertices: FloatArray
    edges: NDArray[np.int64]
    iterations: int
    branches: list[float] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def farthest_point_sampling(
    points: FloatArray, n: int, start: int | None = None
) -> NDArray[np.int64]:
    """Indices of ``n`` farthest-point samples of ``points`` (M, 3).

    Starts from ``start`` or, by default, the point farthest from the centroid, so the
    selection does not depend on the order or the pose of the cloud.
    """
    m = points.shape[0]
    n = min(n, m)
    if start is None:
        start = int(np.argmax(np.sum((points - points.mean(axis=0)) ** 2, axis=1)))
    chosen = np.empty(n, dtype=np.int64)
    chosen[0] = start
    distance = np.sum((points - points[start]) ** 2, axis=1)
    for i in range(1, n):
        chosen[i] = int(np.argmax(distance))
        np.minimum(distance, np.sum((points - points[chosen[i]]) ** 2, axis=1), out=distance)
    return chosen


def contract(
    points: FloatArray,
    n_neighbours: int = 12,
    contraction_growth: float = 3.0,
    max_iterations: int = 10,
    tolerance: float = 0.05,
) -> tuple[FloatArray, int]:
    """Laplacian-based contraction of normalised ``points`` (S, 3) toward the medial curve.

    :param points: evenly spaced points, normalised to unit RMS radius.
    :param n_neighbours: neighbourhood size for the attraction weights.
    :param contraction_growth: ``s_L``, the factor W_L grows by per iteration.
    :param max_iterations: hard cap on iterations.
    :param tolerance: stop when the mean point displacement of an iteration falls below
        ``tolerance`` times the largest displacement of an earlier iteration.
    :return: contracted points (S, 3) and the number of iterations run.
    """
    robust_laplacian = require("robust_laplacian", "skeleton extraction")
    tree = cKDTree(points)
    distances, neighbours = tree.query(points, k=n_neighbours + 1)
    spacing = float(distances[:, 1:].mean())
    neighbours = neighbours[:, 1:]

    def spread(y: FloatArray) -> FloatArray:
        return np.sum((y[neighbours] - y[:, None]) ** 2, axis=-1).mean(axis=1)

    spread0 = spread(points)
    w_high = np.ones(points.shape[0])
    w_low = spacing**2
    current = points.copy()
    mass0 = None
    iteration = 0
    peak_move = 0.0
    for iteration in range(1, max_iterations + 1):
        stiffness, mass = robust_laplacian.point_cloud_laplacian(current, mollify_factor=1e-5)
        if mass0 is None:
            mass0 = np.maximum(mass.diagonal(), 1e-12 * mass.diagonal().max())
        laplacian = sp.diags(1.0 / mass0) @ stiffness
        system = (w_low**2 * (laplacian.T @ laplacian) + sp.diags(w_high**2)).tocsc()
        updated = splu(system).solve(w_high[:, None] ** 2 * current)
        if not np.all(np.isfinite(updated)):
            break
        moved = float(np.mean(np.linalg.norm(updated - current, axis=1)))
        current = updated
        w_high = np.clip(np.sqrt(spread0 / np.maximum(spread(current), 1e-12 * spread0)), 1, 1e4)
        w_low *= contraction_growth
        peak_move = max(peak_move, moved)
        # Contraction accelerates, then stalls once the points reach the medial curve;
        # iterating further only collapses the curve lengthwise.
        if iteration >= 3 and moved < tolerance * peak_move:
            break
    return current, iteration


def _graph_path(
    contracted: FloatArray, vertices_index: NDArray[np.int64], ring: NDArray[np.int64]
) -> tuple[FloatArray, NDArray[np.int64], list[int], list[float]]:
    """Skeleton graph (vertices, edges), its principal path and side-branch lengths."""
    vertices = contracted[vertices_index]
    label = cKDTree(vertices).query(contracted)[1]
    a = np.repeat(label, ring.shape[1])
    b = label[ring.ravel()]
    keep = a != b
    pairs = np.unique(np.sort(np.stack([a[keep], b[keep]], axis=1), axis=1), axis=0)
    n = vertices.shape[0]
    lengths = np.linalg.norm(vertices[pairs[:, 0]] - vertices[pairs[:, 1]], axis=1)
    graph = sp.coo_matrix((lengths + 1e-12, (pairs[:, 0], pairs[:, 1])), shape=(n, n)).tocsr()
    n_parts, part = connected_components(graph, directed=False)
    if n_parts > 1:
        biggest = np.argmax(np.bincount(part))
        sub = np.flatnonzero(part == biggest)
    else:
        sub = np.arange(n)
    tree = minimum_spanning_tree(graph[sub][:, sub])
    tree = tree + tree.T
    d0 = shortest_path(tree, indices=0, directed=False)
    end_a = int(np.argmax(np.where(np.isfinite(d0), d0, -1)))
    da, predecessors = shortest_path(tree, indices=end_a, directed=False, return_predecessors=True)
    end_b = int(np.argmax(np.where(np.isfinite(da), da, -1)))
    path = [end_b]
    while path[-1] != end_a:
        path.append(int(predecessors[path[-1]]))
    on_path = np.zeros(sub.size, bool)
    on_path[path] = True
    # Length of each side branch: farthest tree distance from its attachment on the path.
    dist_to_path = shortest_path(tree, indices=np.flatnonzero(on_path), directed=False).min(axis=0)
    branches: list[float] = []
    off = ~on_path
    if np.any(off):
        n_comp, comp = connected_components(tree[off][:, off], directed=False)
        off_depth = dist_to_path[off]
        branches = [float(off_depth[comp == c].max()) for c in range(n_comp)]
    edges = np.stack(np.nonzero(sp.triu(tree)), axis=1)
    return vertices[sub], edges, path, branches


def extract_skeleton(
    points: FloatArray,
    n_samples: int = 2000,
    n_neighbours: int = 12,
    contraction_growth: float = 3.0,
    max_iterations: int = 10,
    min_elongation: float = 0.5,
    branch_warning: float = 0.08,
    branch_error: float = 0.25,
) -> Skeleton:
    """Curve skeleton and principal path of a cleaned cloud (metres).

    :param points: shape (N, 3), cleaned.
    :param n_samples: size of the evenly spaced subset that is contracted.
    :param n_neighbours: neighbourhood size (attraction weights, connectivity).
    :param contraction_growth: ``s_L`` of Cao et al.
    :param max_iterations: cap on contraction iterations.
    :param min_elongation: if the contracted path is shorter than this fraction of the
        object's extent along the same direction, the contraction is degenerate (compact
        body) and the principal axis is used instead.
    :param branch_warning: side branches longer than this fraction of the main path are
        reported.
    :param branch_error: side branches longer than this fraction raise
        :class:`BranchingError`.
    :raises SkeletonError: the contraction produced no usable path.
    :raises BranchingError: the skeleton is strongly branched.
    """
    centre = points.mean(axis=0)
    scale = float(np.sqrt(np.mean(np.sum((points - centre) ** 2, axis=1))))
    normalised = (points - centre) / scale
    coarse = downsample_to(normalised, 4 * n_samples)
    subset = coarse[farthest_point_sampling(coarse, n_samples)]
    contracted, iterations = contract(
        subset, n_neighbours, contraction_growth, max_iterations=max_iterations
    )
    if not np.all(np.isfinite(contracted)):
        raise SkeletonError("the Laplacian contraction diverged (non-finite positions)")
    ring = cKDTree(subset).query(subset, k=n_neighbours + 1)[1][:, 1:]
    spacing = float(np.mean(np.linalg.norm(subset[ring[:, 0]] - subset, axis=1)))

    # Principal axis of the contracted points; compare their reach along it with the object's.
    _, _, axes = np.linalg.svd(contracted - contracted.mean(axis=0), full_matrices=False)
    direction = axes[0]
    object_extent = float(np.ptp(normalised @ direction))
    notes: list[str] = []
    method = PATH_CONTRACTION
    n_vertices = int(np.clip(object_extent / (2.5 * spacing), 8, 200))
    vertex_index = farthest_point_sampling(contracted, n_vertices)
    vertices, edges, path, branches = _graph_path(contracted, vertex_index, ring)
    path_points = vertices[path]
    path_length = float(np.sum(np.linalg.norm(np.diff(path_points, axis=0), axis=1)))
    contracted_extent = float(np.ptp(contracted @ direction))
    if contracted_extent < min_elongation * object_extent or len(path) < 4:
        method = PATH_PRINCIPAL_AXIS
        notes.append(
            f"contraction degenerated to a compact blob ({contracted_extent * scale * 1e3:.1f} mm "
            f"of an object extent of {object_extent * scale * 1e3:.1f} mm along its principal "
            "axis): the skeleton is the principal axis of the contracted points"
        )
        mid = contracted.mean(axis=0)
        span = 0.5 * contracted_extent
        path_points = mid + np.linspace(-span, span, 8)[:, None] * direction
        path_length = 2 * span
        branches = []
    else:
        significant = [b for b in branches if b > branch_warning * path_length]
        strong = [b for b in significant if b > branch_error * path_length]
        if strong:
            raise BranchingError(
                f"the skeleton is strongly branched: a side branch of "
                f"{max(strong) * scale * 1e3:.1f} mm against a main path of "
                f"{path_length * scale * 1e3:.1f} mm ({max(strong) / path_length:.0%}); only "
                "single-path objects are supported"
            )
        for b in significant:
            notes.append(
                f"side branch of {b * scale * 1e3:.1f} mm ignored (main path "
                f"{path_length * scale * 1e3:.1f} mm); multi-branch objects are not supported yet"
            )
        branches = significant
    return Skeleton(
        path=path_points * scale + centre,
        method=method,
        contracted=contracted * scale + centre,
        vertices=vertices * scale + centre,
        edges=edges,
        iterations=iterations,
        branches=[b * scale for b in branches],
        notes=notes,
    )
