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
    :param branch_tips, branch_roots: for each entry of ``branches``, the position of its
        tip and of the main-path vertex it leaves from (metres).
    :param path_length: length of the principal path (metres).
    :param loop_length: length of the longest cycle of the skeleton graph (metres, 0 if
        none): the graph of a ring or a handle closes on itself.
    :param loop_centre: the centroid of that cycle's vertices (metres).
    """

    path: FloatArray
    method: str
    contracted: FloatArray
    vertices: FloatArray
    edges: NDArray[np.int64]
    iterations: int
    branches: list[float] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    branch_tips: list[list[float]] = field(default_factory=list)
    branch_roots: list[list[float]] = field(default_factory=list)
    path_length: float = 0.0
    loop_length: float = 0.0
    loop_centre: list[float] = field(default_factory=list)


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
) -> tuple[
    FloatArray,
    NDArray[np.int64],
    list[int],
    list[dict[str, object]],
    tuple[float, NDArray[np.int64]],
]:
    """Skeleton graph, its principal path, side branches and longest cycle.

    :return: vertices, edges (of the spanning tree), the principal path (vertex indices),
        per side branch ``{"length", "tip", "root"}`` (normalised units, vertex indices)
        and ``(length, vertices)`` of the longest cycle closed by a graph edge that the
        spanning tree leaves out.
    """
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
    subgraph = graph[sub][:, sub]
    tree = minimum_spanning_tree(subgraph)
    tree = tree + tree.T
    tree_distance = shortest_path(tree, directed=False)
    d0 = tree_distance[0]
    end_a = int(np.argmax(np.where(np.isfinite(d0), d0, -1)))
    da, predecessors = shortest_path(tree, indices=end_a, directed=False, return_predecessors=True)
    end_b = int(np.argmax(np.where(np.isfinite(da), da, -1)))
    path = [end_b]
    while path[-1] != end_a:
        path.append(int(predecessors[path[-1]]))
    on_path = np.zeros(sub.size, bool)
    on_path[path] = True
    path_index = np.flatnonzero(on_path)
    # Length of each side branch: farthest tree distance from its attachment on the path.
    to_path = tree_distance[path_index]  # (P, V)
    dist_to_path = to_path.min(axis=0)
    nearest_on_path = path_index[to_path.argmin(axis=0)]
    branches: list[dict[str, object]] = []
    off = ~on_path
    if np.any(off):
        off_index = np.flatnonzero(off)
        n_comp, comp = connected_components(tree[off][:, off], directed=False)
        for c in range(n_comp):
            members = off_index[comp == c]
            tip = int(members[np.argmax(dist_to_path[members])])
            branches.append(
                {"length": float(dist_to_path[tip]), "tip": tip, "root": int(nearest_on_path[tip])}
            )
    # Cycles: every graph edge missing from the spanning tree closes one.
    loop: tuple[float, NDArray[np.int64]] = (0.0, np.zeros(0, dtype=np.int64))
    upper = sp.triu(subgraph + subgraph.T).tocoo()
    in_tree = np.asarray(tree[upper.row, upper.col]).ravel() > 0
    if np.any(~in_tree):
        rows, cols, weight = upper.row[~in_tree], upper.col[~in_tree], upper.data[~in_tree]
        cycle = tree_distance[rows, cols] + weight
        best = int(np.argmax(cycle))
        walk = [int(cols[best])]
        _, pred = shortest_path(
            tree, indices=int(rows[best]), directed=False, return_predecessors=True
        )
        while walk[-1] != rows[best] and walk[-1] >= 0:
            walk.append(int(pred[walk[-1]]))
        loop = (float(cycle[best]), np.asarray(walk, dtype=np.int64))
    edges = np.stack(np.nonzero(sp.triu(tree)), axis=1)
    return vertices[sub], edges, path, branches, loop


def extract_skeleton(
    points: FloatArray,
    n_samples: int = 2000,
    n_neighbours: int = 12,
    contraction_growth: float = 3.0,
    max_iterations: int = 10,
    min_elongation: float = 0.5,
    branch_warning: float = 0.08,
    branch_error: float = 0.25,
    raise_branching: bool = True,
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
    :param raise_branching: raise :class:`BranchingError` here (False: the caller checks
        ``branches`` itself, after ruling out a compact object).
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
    vertices, edges, path, branch_info, loop = _graph_path(contracted, vertex_index, ring)
    branches = [float(b["length"]) for b in branch_info]  # type: ignore[arg-type]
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
        branch_info = []
    else:
        significant = [b for b in branch_info if b["length"] > branch_warning * path_length]  # type: ignore[operator]
        strong = [b for b in significant if b["length"] > branch_error * path_length]  # type: ignore[operator]
        if strong and raise_branching:
            raise branching_error(
                max(float(b["length"]) for b in strong) * scale,  # type: ignore[arg-type]
                path_length * scale,
            )
        for b in significant:
            notes.append(
                f"side branch of {float(b['length']) * scale * 1e3:.1f} mm ignored (main path "  # type: ignore[arg-type]
                f"{path_length * scale * 1e3:.1f} mm); multi-branch objects are not supported yet"
            )
        branch_info = significant
        branches = [float(b["length"]) for b in significant]  # type: ignore[arg-type]
    return Skeleton(
        path=path_points * scale + centre,
        method=method,
        contracted=contracted * scale + centre,
        vertices=vertices * scale + centre,
        edges=edges,
        iterations=iterations,
        branches=[b * scale for b in branches],
        notes=notes,
        branch_tips=[(vertices[int(b["tip"])] * scale + centre).tolist() for b in branch_info],  # type: ignore[call-overload]
        branch_roots=[(vertices[int(b["root"])] * scale + centre).tolist() for b in branch_info],  # type: ignore[call-overload]
        path_length=path_length * scale,
        loop_length=loop[0] * scale,
        loop_centre=(vertices[loop[1]].mean(axis=0) * scale + centre).tolist()
        if loop[1].size
        else [],
    )


def branching_error(
    branch: float,
    path_length: float,
    tip: list[float] | None = None,
    root: list[float] | None = None,
) -> BranchingError:
    """The :class:`BranchingError` for a side branch of length ``branch`` (metres)."""
    where = ""
    if tip is not None and root is not None:
        where = (
            f" (it leaves the main path at ({', '.join(f'{1e3 * x:.0f}' for x in root)}) mm "
            f"and ends at ({', '.join(f'{1e3 * x:.0f}' for x in tip)}) mm)"
        )
    return BranchingError(
        f"the skeleton is strongly branched: a side branch of {branch * 1e3:.1f} mm against "
        f"a main path of {path_length * 1e3:.1f} mm ({branch / path_length:.0%}){where}; only "
        "single-tube objects are supported: crop the scan to one tube (cut the branch off "
        "with a plane) and fit again"
    )
