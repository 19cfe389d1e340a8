"""Decomposition of the curve skeleton graph into branches (issue 24; paper Sec. II-B).

The paper fits one tube per skeleton branch "under the assumption that the curve skeleton
has either a single path or can be semantically decomposed into separate branches". This
module does the decomposition on the contracted skeleton of :mod:`.skeleton` (its spanning
tree over the skeleton vertices):

1. **Local radius.** Every cloud point is assigned to its nearest skeleton vertex; a
   vertex's radius is the median distance of its points (metres).
2. **Spur pruning.** A *spur* is the chain from a leaf (degree 1) to the first vertex of
   degree >= 3 (its junction). Contraction of a noisy or flat-ended tube leaves spurs whose
   tip stays inside the tube (a ribbon of contracted points, the corners of a lid). A real
   side branch sticks out of the tube it leaves. With ``d`` the distance from the spur's
   tip to the rest of the tree (its edges), ``R`` the radius of the rest at that nearest
   point and ``r`` the spur's own radius (the median over its outer half), the spur's
   surface reaches ``d + r`` from the rest's axis, against the rest's surface at ``R``:

       protrusion = d + r - R.

   The spur is **kept** when ``protrusion >= PRUNE_PROTRUSION * max(r, PRUNE_MIN_RADIUS
   * R)``: the branch stands out of its parent by more than its own radius (it is a tube,
   not a bump), and the radius used is at least a quarter of the parent's (a thin spur of
   contracted noise has a tiny radius). Otherwise it is pruned, the least protruding spur
   first, and the degrees are recomputed (a pruned spur can turn its junction into a plain
   path vertex). The threshold comes from the noisy procedural objects
   (:mod:`.branch_shapes`: Y, T, fork, nozzle with dome, lid and mixed ends, 0.5 mm
   noise, and 1 mm noise with missing patches, seed 1) and the objects without a junction
   (built-ins, cap objects, flat-ended procedural objects, an open cone): every real
   branch and tube end there reads 1.86 or more (the lowest: the 25 mm nozzle with a lid
   end, 1 mm noise and patches), every noise spur 1.37 or less (the highest: a spur into
   the rim of the 1 mm-fillet can's lid, 1 mm noise and patches, 57 mm long, which the
   single-tube fit refuses as a branch). The margin is thin on both sides: a shorter real
   branch than the nozzle's, or a sharper rim, can fall on the wrong side; the benchmark
   (``benchmarks/bench_branches.py``) reruns the objects at a second seed.
3. **Junctions.** Vertices of degree >= 3 after pruning; two of them joined by a chain
   shorter than :data:`JUNCTION_MERGE` times their larger radius are one junction (the
   contracted points of a hub spread over a few vertices). Each junction then moves to
   the least-squares meeting point of its branches' axes (the contracted hub is pulled
   towards the thicker or more oblique branch; the axes meet where the tubes do), if that
   point lies within :data:`JUNCTION_MAX_MOVE` junction radii of the hub. Measured on the
   procedural objects, a junction lies 0.04-1.0 junction radii from the true one, up to
   1.8 radii on the oblique fork (mixed ends, 1 mm noise and missing patches, 20k points):
   the blend of a hub has no sharper location in the contracted skeleton.
4. **Branches.** The chains between leaves and junctions, each an ordered point chain
   (the skeleton vertices, the junction's centre at a junction end), ready for
   :func:`~.curve.build_curve`.

Lengths in metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from rolling_env.errors import GeometryError
from rolling_env.geometry.skeleton import PATH_PRINCIPAL_AXIS, Skeleton

FloatArray = NDArray[np.float64]

PRUNE_PROTRUSION = 1.5
"""A spur is a real branch when it protrudes from its parent by at least this many of its
radii (module docstring, step 2)."""

PRUNE_MIN_RADIUS = 0.25
"""The spur radius in the pruning rule is at least this fraction of the parent's radius."""

JUNCTION_MERGE = 1.5
"""Junctions closer (along the tree) than this many of their larger radius are merged."""

JUNCTION_AXIS_REACH = 3.0
"""Branch axes are fitted between one and this many junction radii from the hub."""

JUNCTION_MAX_MOVE = 1.0
"""A junction moves to its axes' meeting point only if that lies within this many junction
radii of the hub (farther: the axes are bent or nearly parallel, keep the hub)."""

EDGE_LIMIT = 3.0
"""Tree edges longer than this many median edge lengths are replaced (:func:`tidy_edges`)."""


@dataclass
class Spur:
    """A leaf chain judged by the pruning rule (lengths in metres).

    :param tip: the leaf's position (3,); ``root`` its junction's.
    :param length: chain length from the junction to the leaf.
    :param protrusion: ``d + r - R`` (module docstring); ``radius`` the spur's ``r``,
        ``parent_radius`` the rest's ``R``.
    :param kept: the rule kept it (a branch) or pruned it.
    """

    tip: FloatArray
    root: FloatArray
    length: float
    protrusion: float
    radius: float
    parent_radius: float
    kept: bool

    @property
    def ratio(self) -> float:
        """Protrusion in units of the rule's radius ``max(r, PRUNE_MIN_RADIUS R)``."""
        return self.protrusion / max(self.radius, PRUNE_MIN_RADIUS * self.parent_radius, 1e-12)


@dataclass
class Branch:
    """One branch of the skeleton: an ordered chain between two nodes.

    :param path: ordered chain (P, 3), metres, P >= 2.
    :param ends: the kind of each end, ``"leaf"`` or ``"junction"``.
    :param junctions: the index (into :attr:`Decomposition.junctions`) of each end's
        junction, -1 at a leaf.
    :param length: chain length (metres); ``radius`` the median local radius (metres).
    """

    path: FloatArray
    ends: tuple[str, str]
    junctions: tuple[int, int]
    length: float
    radius: float


@dataclass
class Junction:
    """Where three or more branches meet.

    :param position: centre (3,), metres; ``radius`` the local radius there (metres).
    :param branches: indices of the branches that end here.
    """

    position: FloatArray
    radius: float
    branches: list[int] = field(default_factory=list)


@dataclass
class Decomposition:
    """The skeleton graph split into branches (see the module docstring).

    :param branches: the branches; ``junctions`` where they meet; ``leaves`` (K, 3) the
        free ends.
    :param spurs: every leaf chain the pruning rule judged (kept and pruned).
    :param skeleton: the :class:`~.skeleton.Skeleton` it came from.
    :param notes: remarks for a report.
    """

    branches: list[Branch]
    junctions: list[Junction]
    leaves: FloatArray
    spurs: list[Spur]
    skeleton: Skeleton
    notes: list[str] = field(default_factory=list)

    @property
    def pruned(self) -> list[Spur]:
        """The spurs removed as noise."""
        return [s for s in self.spurs if not s.kept]

    def summary(self) -> str:
        """One line: branches, junctions, leaves and pruned spurs."""
        where = "; ".join(
            "(" + ", ".join(f"{1e3 * x:.0f}" for x in j.position) + ") mm" for j in self.junctions
        )
        return (
            f"{len(self.branches)} branch(es), {len(self.junctions)} junction(s)"
            + (f" at {where}" if where else "")
            + f", {len(self.leaves)} leaves, {len(self.pruned)} spur(s) pruned"
        )


def _segment_distance(p: FloatArray, a: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Distance (S,) from ``p`` (3,) to segments ``a``-``b`` (S, 3) and the foot weights (S,)."""
    edge = b - a
    w = np.clip(
        np.sum((p - a) * edge, axis=1) / np.maximum(np.sum(edge * edge, axis=1), 1e-30), 0, 1
    )
    return np.linalg.norm(p - a - w[:, None] * edge, axis=1), w


class _Tree:
    """The skeleton's spanning tree as adjacency sets, with per-vertex radii."""

    def __init__(self, vertices: FloatArray, edges: NDArray[np.int64], radius: FloatArray):
        self.x = vertices
        self.radius = radius
        self.adj: dict[int, set[int]] = {i: set() for i in range(len(vertices))}
        for a, b in edges:
            self.adj[int(a)].add(int(b))
            self.adj[int(b)].add(int(a))
        self.alive = {i for i in self.adj if self.adj[i]}

    def degree(self, i: int) -> int:
        return len(self.adj[i])

    def chain(self, start: int, previous: int = -1) -> list[int]:
        """Vertices from ``start`` along degree-2 vertices to the next node (inclusive).

        ``start`` is a leaf (``previous`` = -1) or a neighbour of the node ``previous``.
        """
        out = [start]
        prev, cur = previous, start
        while True:
            if cur != start or previous != -1:
                if self.degree(cur) != 2:
                    return out
            elif self.degree(cur) != 1:
                return out
            nxt = [k for k in self.adj[cur] if k != prev]
            if not nxt:
                return out
            prev, cur = cur, nxt[0]
            out.append(cur)

    def length(self, chain: list[int]) -> float:
        return float(np.sum(np.linalg.norm(np.diff(self.x[chain], axis=0), axis=1)))

    def remove(self, vertices: list[int]) -> None:
        for v in vertices:
            for k in self.adj[v]:
                self.adj[k].discard(v)
            self.adj[v] = set()
            self.alive.discard(v)

    def edges_without(self, removed: set[int]) -> tuple[FloatArray, FloatArray, NDArray[np.int64]]:
        pairs = [
            (a, b)
            for a in self.alive
            for b in self.adj[a]
            if a < b and a not in removed and b not in removed
        ]
        index = np.array(pairs, dtype=np.int64).reshape(-1, 2)
        return self.x[index[:, 0]], self.x[index[:, 1]], index


def tidy_edges(vertices: FloatArray, edges: NDArray[np.int64]) -> NDArray[np.int64]:
    """The skeleton tree with its overlong edges replaced by the shortest reconnections.

    The skeleton's graph joins the vertices whose contracted points were ring neighbours;
    a point that lagged behind the contraction (next to a hole of the scan) can join two
    far vertices, a shortcut across the object. Edges longer than :data:`EDGE_LIMIT`
    median edges are dropped and the pieces rejoined by their closest vertex pairs (a
    Euclidean spanning tree of the pieces), which keeps a tree.

    :param vertices: (V, 3); ``edges`` (E, 2) a spanning tree of them.
    :return: the edges (E', 2) of a spanning tree of the vertices ``edges`` touched.
    """
    if len(edges) == 0:
        return edges
    length = np.linalg.norm(vertices[edges[:, 0]] - vertices[edges[:, 1]], axis=1)
    keep = edges[length <= EDGE_LIMIT * np.median(length)]
    used = np.unique(edges)
    label = {int(v): int(v) for v in used}

    def find(v: int) -> int:
        while label[v] != v:
            label[v] = label[label[v]]
            v = label[v]
        return v

    for a, b in keep:
        label[find(int(a))] = find(int(b))
    out = [tuple(e) for e in keep.tolist()]
    while len({find(int(v)) for v in used}) > 1:
        root = np.array([find(int(v)) for v in used])
        main = used[root == root[0]]
        other = used[root != root[0]]
        gap = np.linalg.norm(vertices[main][:, None] - vertices[other][None], axis=-1)
        i, j = np.unravel_index(int(np.argmin(gap)), gap.shape)
        out.append((int(main[i]), int(other[j])))
        label[find(int(other[j]))] = find(int(main[i]))
    return np.array(out, dtype=np.int64).reshape(-1, 2)


def _judge(tree: _Tree, leaf: int) -> Spur | None:
    """The :class:`Spur` of ``leaf`` (None when its chain reaches no junction)."""
    chain = tree.chain(leaf)
    root = chain[-1]
    if tree.degree(root) < 3:
        return None
    own = chain[:-1]
    a, b, index = tree.edges_without(set(own))
    if len(index) == 0:
        return None
    distance, w = _segment_distance(tree.x[leaf], a, b)
    k = int(np.argmin(distance))
    near = index[k]
    parent = float((1 - w[k]) * tree.radius[near[0]] + w[k] * tree.radius[near[1]])
    outer = own[: max(1, (len(own) + 1) // 2)]
    r = float(np.median(tree.radius[outer]))
    protrusion = float(distance[k]) + r - parent
    spur = Spur(tree.x[leaf], tree.x[root], tree.length(chain), protrusion, r, parent, False)
    spur.kept = spur.ratio >= PRUNE_PROTRUSION
    return spur


def decompose(skeleton: Skeleton, cloud: FloatArray) -> Decomposition:
    """Branches, junctions and leaves of a skeleton (module docstring).

    :param skeleton: from :func:`~.skeleton.extract_skeleton` (``raise_branching=False``).
    :param cloud: the cleaned cloud (N, 3) it was extracted from (metres).
    """
    vertices = np.asarray(skeleton.vertices, dtype=float)
    probe = cloud[:: max(1, cloud.shape[0] // 20_000)]
    if skeleton.method == PATH_PRINCIPAL_AXIS or len(skeleton.edges) == 0:
        path = np.asarray(skeleton.path, dtype=float)
        radius = float(np.median(cKDTree(path).query(probe)[0]))
        length = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
        branch = Branch(path, ("leaf", "leaf"), (-1, -1), length, radius)
        return Decomposition([branch], [], path[[0, -1]], [], skeleton, list(skeleton.notes))
    distance, label = cKDTree(vertices).query(probe)
    vertex_radius = np.array(
        [
            np.median(distance[label == i]) if np.any(label == i) else np.nan
            for i in range(len(vertices))
        ]
    )
    # Vertices without points (inside a hub): the radius of their nearest neighbours' points.
    missing = np.isnan(vertex_radius)
    if np.any(missing):
        vertex_radius[missing] = cKDTree(probe).query(vertices[missing])[0]
    tree = _Tree(vertices, tidy_edges(vertices, np.asarray(skeleton.edges)), vertex_radius)
    spurs: list[Spur] = []
    while True:
        judged = [
            s
            for leaf in list(tree.alive)
            if tree.degree(leaf) == 1 and (s := _judge_pair(tree, leaf))
        ]
        weak = [(s, c) for s, c in judged if not s.kept]
        if not weak:
            spurs += [s for s, _ in judged]
            break
        spur, chain = min(weak, key=lambda sc: sc[0].ratio)
        spurs.append(spur)
        tree.remove(chain[:-1])
    return _assemble(tree, spurs, skeleton)


def _judge_pair(tree: _Tree, leaf: int) -> tuple[Spur, list[int]] | None:
    spur = _judge(tree, leaf)
    return None if spur is None else (spur, tree.chain(leaf))


def _assemble(tree: _Tree, spurs: list[Spur], skeleton: Skeleton) -> Decomposition:
    """Junction clusters and the chains between nodes of the pruned tree."""
    nodes = [i for i in tree.alive if tree.degree(i) != 2]
    junction_vertices = [i for i in nodes if tree.degree(i) >= 3]
    # Merge junctions joined by a short chain.
    cluster = {j: j for j in junction_vertices}

    def find(j: int) -> int:
        while cluster[j] != j:
            j = cluster[j]
        return j

    for j in junction_vertices:
        for k in tree.adj[j]:
            chain = tree.chain(k, j)
            end = chain[-1]
            near = JUNCTION_MERGE * max(tree.radius[j], tree.radius[end])
            if end in cluster and end != j and tree.length([j, *chain]) < near:
                cluster[find(end)] = find(j)
    groups: dict[int, list[int]] = {}
    for j in junction_vertices:
        groups.setdefault(find(j), []).append(j)
    junctions: list[Junction] = []
    junction_of: dict[int, int] = {}
    for members in groups.values():
        for m in members:
            junction_of[m] = len(junctions)
        junctions.append(
            Junction(tree.x[members].mean(axis=0), float(np.max(tree.radius[members])))
        )
    branches: list[Branch] = []
    seen: set[tuple[int, int]] = set()
    for start in nodes:
        for k in sorted(tree.adj[start]):
            chain = [start, *tree.chain(k, start)]
            end = chain[-1]
            key = (min(start, chain[1]), max(start, chain[1]))
            if key in seen:
                continue
            seen.add(key)
            seen.add((min(end, chain[-2]), max(end, chain[-2])))
            js = tuple(junction_of.get(v, -1) for v in (start, end))
            if js[0] >= 0 and js[0] == js[1]:
                continue  # a chain inside one merged junction
            points = tree.x[chain].copy()
            for side, j in ((0, js[0]), (-1, js[1])):
                if j >= 0:
                    points[side] = junctions[j].position
            ends = tuple("junction" if j >= 0 else "leaf" for j in js)
            branch = Branch(
                points,
                (ends[0], ends[1]),
                (int(js[0]), int(js[1])),
                float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1))),
                float(np.median(tree.radius[chain])),
            )
            branch.radius = _outer_radius(branch, tree.radius[chain], junctions)
            for j in js:
                if j >= 0:
                    junctions[j].branches.append(len(branches))
            branches.append(branch)
    if not branches:  # a single vertex pair or a degenerate tree: the principal path
        path = np.asarray(skeleton.path, dtype=float)
        length = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
        branches = [Branch(path, ("leaf", "leaf"), (-1, -1), length, float(np.median(tree.radius)))]
    leaves = np.array([tree.x[i] for i in nodes if tree.degree(i) == 1]).reshape(-1, 3)
    for j, junction in enumerate(junctions):
        _refine_junction(j, junction, branches)
    return Decomposition(branches, junctions, leaves, spurs, skeleton, list(skeleton.notes))


def _outer_radius(branch: Branch, vertex_radius: FloatArray, junctions: list[Junction]) -> float:
    """Median radius of a branch's vertices farther than a junction radius from its
    junctions (the hub's points inflate the others); all vertices if none is."""
    far = np.ones(len(vertex_radius), dtype=bool)
    for j in branch.junctions:
        if j >= 0:
            reach = junctions[j].radius
            far &= np.linalg.norm(branch.path - junctions[j].position, axis=1) > reach
    return float(np.median(vertex_radius[far] if np.any(far) else vertex_radius))


def lines_meet(
    points: FloatArray,
    directions: FloatArray,
    anchor: FloatArray | None = None,
    tie: float = 0.0,
) -> FloatArray:
    """The point (3,) minimising the summed squared distances to the lines ``points[k] + s
    directions[k]`` (K, 3) plus ``tie`` times the squared distance to ``anchor``.

    :raises GeometryError: fewer than two lines, or (without a tie) all parallel.
    """
    d = np.asarray(directions, dtype=float)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    if len(d) < 2:
        raise GeometryError(f"a meeting point needs two or more lines, got {len(d)}")
    projector = np.eye(3)[None] - d[:, :, None] * d[:, None, :]
    lhs = projector.sum(axis=0) + tie * np.eye(3)
    rhs = np.einsum("kij,kj->i", projector, np.asarray(points, dtype=float))
    if tie > 0.0 and anchor is not None:
        rhs = rhs + tie * np.asarray(anchor, dtype=float)
    if np.linalg.cond(lhs) > 1e8:
        raise GeometryError("the lines are parallel: no meeting point")
    return np.asarray(np.linalg.solve(lhs, rhs), dtype=np.float64)


def _refine_junction(j: int, junction: Junction, branches: list[Branch]) -> None:
    """Move a junction to the least-squares meeting point of its branches' axes.

    The contracted skeleton's hub is pulled towards the thicker or more oblique branches;
    the axes of the branches themselves, fitted (principal direction) to each chain between
    one and :data:`JUNCTION_AXIS_REACH` junction radii from the hub, meet where the tubes
    do. The point minimises the summed squared distances to those lines plus a small tie
    (weight 1e-3) to the hub, so parallel axes (a bar through a T) stay determined. Each
    branch's chain end at the junction moves with it.
    """
    lines = []
    for i in junction.branches:
        path = branches[i].path
        chain = path if branches[i].junctions[0] == j else path[::-1]
        r = np.linalg.norm(chain - junction.position, axis=1)
        part = chain[(r > junction.radius) & (r < JUNCTION_AXIS_REACH * junction.radius)]
        if len(part) >= 2:
            centre = part.mean(axis=0)
            direction = np.linalg.svd(part - centre, full_matrices=False)[2][0]
            lines.append((centre, direction))
    if len(lines) < 2:
        return
    new = lines_meet(
        np.array([c for c, _ in lines]), np.array([d for _, d in lines]), junction.position, 1e-3
    )
    if np.linalg.norm(new - junction.position) > JUNCTION_MAX_MOVE * junction.radius:
        return  # the axes meet far away (curved branches): keep the hub
    junction.position = np.asarray(new, dtype=np.float64)
    for i in junction.branches:
        for side, jj in enumerate(branches[i].junctions):
            if jj == j:
                branches[i].path[0 if side == 0 else -1] = junction.position
        steps = np.diff(branches[i].path, axis=0)
        branches[i].length = float(np.sum(np.linalg.norm(steps, axis=1)))
