"""Closest points on the mesh surface, independent of how the mesh is numbered.

:class:`SurfaceProjector` takes points near the surface to their closest surface points, with
the face each lands on, its barycentric coordinates and the interpolated normal. The slicer
projects every smoothed layer curve with it (phases 5-6 of :mod:`igl_slicer.curves`), and the
evaluation measures the on-surface error with it (:mod:`igl_slicer.metrics`).

The answer does not depend on vertex or face numbering. libigl's AABB tree finds one closest
face. The ring of faces around it is searched with the corners in :attr:`Mesh.vertex_rank`
order, and near-ties are broken by geometry (see :meth:`SurfaceProjector.project`). Most points
skip the search: :func:`face_clearance` proves that no neighbouring face can come within the tie
tolerance of them.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np
import scipy.sparse as sp

from .mesh import Mesh

#: Near-tie tolerance of the surface projection, relative to the mesh's bounding-box diagonal:
#: candidate faces this close to the smallest distance are ranked by geometry, not by index.
TIE_TOL = 1e-10


class SurfaceProjector:
    """Closest points on a mesh (the mesh's own ``igl.AABB``, built once) and interpolated normals.

    Parameters
    ----------
    mesh : Mesh
    """

    def __init__(self, mesh: Mesh):
        self.mesh = mesh
        mesh.aabb  # noqa: B018 (build the tree now; kept on the mesh, so a projector pickles)
        self._mu: np.ndarray | None = None  # face clearances, filled as faces are hit (see _clearance)
        self._hits: np.ndarray | None = None  # queries per face so far

    def serves(self, mesh: Mesh) -> bool:
        """True if this projector was built for ``mesh`` (same object or same arrays)."""
        m = self.mesh
        return m is mesh or (
            m.V.shape == mesh.V.shape and m.F.shape == mesh.F.shape
            and np.array_equal(m.F, mesh.F) and np.array_equal(m.V, mesh.V)
        )

    def project(self, P) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Closest surface points, independent of the numbering of vertices and faces.

        The AABB tree finds one closest face; the candidates are that face and every face sharing
        a vertex with it. Each candidate's closest point is computed from its corners in
        :attr:`Mesh.vertex_rank` order (so bit for bit the same under any renumbering or corner
        roll). Among the candidates within ``TIE_TOL * diagonal`` of the smallest distance, the
        winner has the lexicographically smallest closest point (coordinates rounded to that
        tolerance), then the smallest sorted corner ranks (a geometric face key). A point on an
        edge or vertex shared by several faces therefore always reports the same face, and a point
        equidistant from two facets (on a symmetry plane over a concave crease) the same side.
        A point whose closest point lies deeper inside the AABB's face than that face's clearance
        allows a tie (:func:`face_clearance`: ``mu b > 2 d + 4 tol``) takes the face without the
        search; it gets the search's answer, which most points of a slicing curve do.

        Parameters
        ----------
        P : (k, 3) float64

        Returns
        -------
        Q : (k, 3) float64
            Closest points.
        faces : (k,) int64
            Faces they lie on.
        bary : (k, 3) float64
            Their barycentric coordinates in those faces.
        """
        P = np.ascontiguousarray(P, dtype=np.float64).reshape(-1, 3)
        if P.shape[0] == 0:
            return P.copy(), np.zeros(0, np.int64), np.zeros((0, 3))
        mesh = self.mesh
        sqrD, I, _ = mesh.aabb.squared_distance(mesh.V, mesh.F, P)
        I = np.asarray(I, dtype=np.int64).reshape(-1)
        sqrD = np.asarray(sqrD, dtype=np.float64).reshape(-1)
        tol = TIE_TOL * max(mesh.bbox_diagonal, 1e-300)
        # most points lie so far inside their AABB face, for its clearance, that no other face
        # sharing a vertex with it can come within the tie tolerance: they take that face at once
        # (closest point q at d, any other face g: dist(p, g) >= dist(q, g) - d >= mu b(q) - d,
        # which exceeds d + 4 tol, more than the search's best + tol)
        Q, faces = np.empty_like(P), I.copy()
        mu = self._clearance(I)
        quick = np.flatnonzero(mu > 0.0)
        if quick.size:
            V, corners = mesh.V, self._ranked_faces[I[quick]]
            A, B, C = (np.take(V, corners[:, i], axis=0) for i in range(3))
            Q[quick] = _closest_on_triangles(P[quick], A, B, C)
            d = np.linalg.norm(Q[quick] - P[quick], axis=1)
            deep = mu[quick] * _distance_to_boundary(Q[quick], A, B, C) > 2.0 * d + 4.0 * tol
            quick = quick[deep]
        slow = np.ones(P.shape[0], dtype=bool)
        slow[quick] = False
        slow = np.flatnonzero(slow)
        if slow.size:
            Q[slow], faces[slow] = self._nearest_in_rings(P[slow], I[slow], sqrD[slow], tol)
        return Q, faces, self.barycentric(Q, faces)

    def _nearest_in_rings(self, P: np.ndarray, I: np.ndarray, sqrD: np.ndarray, tol: float):
        """Closest points and faces of ``P`` among the faces sharing a vertex with their AABB faces
        ``I`` (squared distances ``sqrD``), near ties in the geometric order (see :meth:`project`)."""
        mesh = self.mesh
        reach = np.sqrt(np.maximum(sqrD, 0.0)) + 2.0 * tol
        # candidates: the faces sharing a vertex with the AABB's face, point after point
        ptr, ring = self._face_rings
        count = ptr[I + 1] - ptr[I]
        query = np.repeat(np.arange(P.shape[0], dtype=np.int64), count)
        cand = ring[np.arange(query.size, dtype=np.int64) + np.repeat(ptr[I] - (np.cumsum(count) - count), count)]
        # skip the faces whose bounding sphere lies beyond the AABB's distance (they cannot tie);
        # one coordinate at a time, squared: these gathers are the largest arrays of the query
        centre, radius = self._face_spheres
        far = np.square(np.repeat(reach, count) + radius[cand])
        for j in range(3):
            far -= np.square(np.repeat(P[:, j], count) - centre[j][cand])
        keep = np.flatnonzero(far >= 0.0)
        query, cand = query[keep], cand[keep]
        Fr = self._ranked_faces
        V, Pq = mesh.V, np.take(P, query, axis=0)
        C = _closest_on_triangles(Pq, *(np.take(V, Fr[cand, i], axis=0) for i in range(3)))
        d = np.linalg.norm(C - Pq, axis=1)
        # query is ascending and every point keeps its AABB face: per-point minima by segments
        starts = np.flatnonzero(np.r_[True, query[1:] != query[:-1]])
        best = np.minimum.reduceat(d, starts)
        near = d <= best[query] + tol
        q, cand, C = query[near], cand[near], C[near]
        # a point with one candidate left takes it; the ties go through the geometric order
        first = np.flatnonzero(np.r_[True, q[1:] != q[:-1]])
        tied = np.flatnonzero(np.diff(np.r_[first, q.size]) > 1)
        if tied.size:
            rows = np.flatnonzero(np.isin(q, q[first[tied]]))
            G = np.round(C[rows] / tol)
            R = mesh.vertex_rank[Fr[cand[rows]]]
            pick = rows[np.lexsort((R[:, 2], R[:, 1], R[:, 0], G[:, 2], G[:, 1], G[:, 0], q[rows]))]
            first[tied] = pick[np.r_[True, q[pick][1:] != q[pick][:-1]]]
        return C[first], cand[first]

    def _clearance(self, faces: np.ndarray) -> np.ndarray:
        """Per face of ``faces``, a factor ``mu`` in [0, 1] such that every other face sharing a
        vertex with it lies at least ``mu * b(x)`` from each of its points x, ``b(x)`` being x's
        distance to the face's boundary (:func:`face_clearance`, shrunk by 1e-6 against
        round-off); 0 (no shortcut) for a face asked about fewer than three times so far.

        A face's factor costs about what two or three searches over its neighbours do, so it is
        computed, once, for the faces that queries keep landing on (three times or more over all
        calls: curves at many samples per face, repeated passes).
        """
        m = self.mesh.n_faces
        if self._mu is None:
            self._mu, self._hits = np.full(m, np.nan), np.zeros(m, dtype=np.int64)
        self._hits += np.bincount(faces, minlength=m)
        todo = np.unique(faces[np.isnan(self._mu[faces]) & (self._hits[faces] >= 3)])
        if todo.size:
            self._mu[todo] = face_clearance(self.mesh, todo) * (1.0 - 1e-6)
        mu = self._mu[faces]
        return np.where(np.isnan(mu), 0.0, mu)

    @cached_property
    def _face_rings(self) -> tuple[np.ndarray, np.ndarray]:
        """CSR ``(ptr, faces)``: the faces sharing a vertex with face f are ``faces[ptr[f]:ptr[f+1]]``."""
        mesh = self.mesh
        m = mesh.n_faces
        A = sp.csr_matrix(
            (np.ones(3 * m, dtype=np.int32), (np.repeat(np.arange(m), 3), mesh.F.reshape(-1))),
            shape=(m, mesh.n_vertices),
        )
        R = (A @ A.T).tocsr()
        R.sort_indices()
        return R.indptr.astype(np.int64), R.indices.astype(np.int64)

    @cached_property
    def _face_spheres(self) -> tuple[np.ndarray, np.ndarray]:
        """Per face, the centroid as three contiguous coordinate rows (3, m) and the largest corner
        distance from it, enlarged by 1e-12 relative (m,): a sphere holding the face despite round-off."""
        X = self.mesh.V[self._ranked_faces]
        centre = (X[:, 0] + X[:, 1] + X[:, 2]) / 3.0
        D = X - centre[:, None, :]
        radius = np.sqrt(np.einsum("ijk,ijk->ij", D, D).max(axis=1)) * (1.0 + 1e-12)
        return np.ascontiguousarray(centre.T), radius

    @cached_property
    def _ranked_faces(self) -> np.ndarray:
        """(m, 3) each face's corners sorted by :attr:`Mesh.vertex_rank`."""
        F = self.mesh.F
        order = np.argsort(self.mesh.vertex_rank[F], axis=1)
        return np.take_along_axis(F, order, axis=1)

    def barycentric(self, P, faces) -> np.ndarray:
        """(k, 3) barycentric coordinates of points ``P`` (k, 3) in ``faces`` (k,), clipped to the face."""
        V, F = self.mesh.V, self.mesh.F
        a, b, c = V[F[faces, 0]], V[F[faces, 1]], V[F[faces, 2]]
        v0, v1, v2 = b - a, c - a, np.asarray(P, dtype=np.float64) - a
        d00 = np.einsum("ij,ij->i", v0, v0)
        d01 = np.einsum("ij,ij->i", v0, v1)
        d11 = np.einsum("ij,ij->i", v1, v1)
        d20 = np.einsum("ij,ij->i", v2, v0)
        d21 = np.einsum("ij,ij->i", v2, v1)
        den = d00 * d11 - d01 * d01
        safe = np.where(den > 0, den, 1.0)
        v = np.where(den > 0, (d11 * d20 - d01 * d21) / safe, 1.0 / 3.0)
        w = np.where(den > 0, (d00 * d21 - d01 * d20) / safe, 1.0 / 3.0)
        B = np.clip(np.stack([1.0 - v - w, v, w], axis=1), 0.0, None)
        return B / B.sum(axis=1, keepdims=True)

    def normals(self, faces, bary) -> np.ndarray:
        """(k, 3) unit normals: vertex normals interpolated with ``bary``, face normal if they cancel."""
        faces = np.asarray(faces, dtype=np.int64)
        Nv = self.mesh.vertex_normals[self.mesh.F[faces]]  # (k, 3, 3)
        N = np.einsum("ij,ijk->ik", bary, Nv)
        norm = np.linalg.norm(N, axis=1, keepdims=True)
        bad = norm[:, 0] < 1e-12
        N = np.divide(N, norm, out=np.zeros_like(N), where=norm > 0)
        if bad.any():
            N[bad] = self.mesh.face_normals[faces[bad]]
        return N


def _closest_on_triangles(P: np.ndarray, A: np.ndarray, B: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Closest points of ``P`` (k, 3) on the triangles ``(A, B, C)`` (k, 3 each), by Voronoi region.

    Each point's region is the first of (vertex A, vertex B, edge AB, vertex C, edge AC, edge BC,
    interior) whose test it passes; its closest point is computed for the rows of that region only.
    """

    def dot(x, y):
        return np.einsum("ij,ij->i", x, y)

    ab, ac, ap, bp, cp = B - A, C - A, P - A, P - B, P - C
    d1, d2, d3, d4, d5, d6 = dot(ab, ap), dot(ac, ap), dot(ab, bp), dot(ac, bp), dot(ab, cp), dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    tests = [
        (d1 <= 0) & (d2 <= 0),  # vertex A
        (d3 >= 0) & (d4 <= d3),  # vertex B
        (vc <= 0) & (d1 >= 0) & (d3 <= 0),  # edge AB
        (d6 >= 0) & (d5 <= d6),  # vertex C
        (vb <= 0) & (d2 >= 0) & (d6 <= 0),  # edge AC
        (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0),  # edge BC
    ]
    region = np.full(P.shape[0], len(tests), dtype=np.int8)  # interior unless a test applies
    for i in range(len(tests) - 1, -1, -1):  # the first test that applies wins
        region[tests[i]] = i

    def ratio(num, den):
        return np.clip(np.divide(num, den, out=np.zeros_like(num), where=den != 0), 0.0, 1.0)

    Q = np.empty_like(P)
    for i, corner in ((0, A), (1, B), (3, C)):
        r = region == i
        Q[r] = corner[r]
    r = np.flatnonzero(region == 2)
    Q[r] = A[r] + ratio(d1[r], d1[r] - d3[r])[:, None] * ab[r]
    r = np.flatnonzero(region == 4)
    Q[r] = A[r] + ratio(d2[r], d2[r] - d6[r])[:, None] * ac[r]
    r = np.flatnonzero(region == 5)
    e4, e5 = d4[r] - d3[r], d5[r] - d6[r]
    Q[r] = B[r] + ratio(e4, e4 + e5)[:, None] * (C[r] - B[r])
    r = np.flatnonzero(region == 6)
    den = va[r] + vb[r] + vc[r]
    Q[r] = A[r] + ratio(vb[r], den)[:, None] * ab[r] + ratio(vc[r], den)[:, None] * ac[r]
    return Q


def _distance_to_boundary(Q: np.ndarray, A: np.ndarray, B: np.ndarray, C: np.ndarray) -> np.ndarray:
    """(k,) distances of points ``Q`` in the planes of the triangles ``(A, B, C)`` to the lines of
    their edges, the smallest of the three: a point's distance to its triangle's boundary (0 on it)."""

    def to_line(a, b):
        e = b - a
        return np.linalg.norm(np.cross(Q - a, e), axis=1) / np.maximum(np.linalg.norm(e, axis=1), 1e-300)

    return np.minimum(np.minimum(to_line(A, B), to_line(B, C)), to_line(C, A))


def face_clearance(mesh: Mesh, faces=None) -> np.ndarray:
    """Per face f (of ``faces``, default all) a factor ``c`` in [0, 1] with
    ``dist(x, g) >= c * b(x)`` for every point x of f and every other face g sharing a vertex with
    f, ``b(x)`` being x's distance to f's boundary.

    * g shares an edge with f: g lies in the half-plane bounded by the edge's line that makes
      the angle ``theta`` with f's. For x in f the nearest point of that half-plane is on the line
      when ``theta >= 90 deg``, else at ``dist(x, line) sin(theta)``, and ``dist(x, line) >= b(x)``:
      the factor is 1 for ``theta >= 90 deg``, else ``sin(theta)``.
    * g shares only the vertex v: seen along the unit mean normal w at v, the fan of v is
      embedded (every face keeps its orientation and the projected corner angles add up to one
      turn, less at a boundary vertex), so the projected sectors of f and g lie at least
      ``gap`` apart (the smallest projected corner angle at v; at a boundary vertex also the open
      angle). Every direction from v into f or g lies within ``alpha`` of the plane normal to w
      (``alpha``: the largest angle between w and a normal of v's faces), so two such
      directions are at least ``gamma = 2 asin(cos(alpha) sin(gap / 2))`` apart. Then x lies at
      least ``|x - v| sin(min(gamma, 90 deg)) >= b(x) sin(min(gamma, 90 deg))`` from g's wedge
      at v, which holds g.

    A factor is 0 where the argument does not apply: a fan that is not embedded or not
    manifold, an edge with more than two faces, degenerate faces. Only the fans of the faces'
    vertices and their edges are looked at.
    """
    F, FE = mesh.F, mesh.face_edges
    faces = np.arange(mesh.n_faces) if faces is None else np.asarray(faces, dtype=np.int64).reshape(-1)
    if faces.size == 0:
        return np.zeros(0)
    verts, local = np.unique(F[faces], return_inverse=True)
    at_vertex = _fan_clearance(mesh, verts)[local.reshape(-1, 3)]
    edges, local = np.unique(FE[faces], return_inverse=True)
    at_edge = _edge_clearance(mesh, edges)[local.reshape(-1, 3)]
    return np.minimum(at_vertex.min(axis=1), at_edge.min(axis=1))


def _fan_clearance(mesh: Mesh, verts: np.ndarray) -> np.ndarray:
    """(len(verts),) ``sin(min(gamma, 90 deg))`` of :func:`face_clearance` for the fans of ``verts``
    (ascending), 0 where the fan is not an embedded manifold fan."""
    V, F = mesh.V, mesh.F
    ptr, vf = mesh.vertex_faces
    count = ptr[verts + 1] - ptr[verts]
    owner = np.repeat(np.arange(verts.size), count)  # the corners around each vertex
    f = vf[np.arange(int(count.sum())) + np.repeat(ptr[verts] - (np.cumsum(count) - count), count)]
    k = np.argmax(F[f] == verts[owner][:, None], axis=1)
    p0 = V[verts[owner]]
    a, b = V[F[f, (k + 1) % 3]] - p0, V[F[f, (k + 2) % 3]] - p0
    N = np.cross(a, b)
    area2 = np.sqrt(np.einsum("ij,ij->i", N, N))
    w = np.stack([np.bincount(owner, weights=N[:, j], minlength=verts.size) for j in range(3)], axis=1)
    w_len = np.sqrt(np.einsum("ij,ij->i", w, w))
    w = np.divide(w, w_len[:, None], out=np.zeros_like(w), where=w_len[:, None] > 0)[owner]
    s = np.einsum("ij,ij->i", N, w)  # (a x b) . w: the projected orientation of the corner
    lab = np.sqrt(np.einsum("ij,ij->i", a, a) * np.einsum("ij,ij->i", b, b))
    ok = (s > 1e-9 * lab) & (area2 > 0)
    angle = np.arctan2(s, np.einsum("ij,ij->i", a, b) - np.einsum("ij,ij->i", a, w) * np.einsum("ij,ij->i", b, w))
    cos_tilt = np.divide(s, area2, out=np.zeros_like(s), where=area2 > 0)
    n = verts.size
    turn = np.bincount(owner, weights=angle, minlength=n)
    starts = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])  # every vertex has a face
    smallest = np.minimum.reduceat(angle, starts)
    tilt = np.arccos(np.clip(np.minimum.reduceat(cos_tilt, starts), -1.0, 1.0))
    valid = np.logical_and.reduceat(ok, starts)
    border = mesh.boundary_edge_count[verts]  # a manifold fan: 0 boundary edges inside, 2 at the boundary
    interior = border == 0
    embedded = valid & np.where(interior, np.abs(turn - 2 * np.pi) <= 1e-6, (border == 2) & (turn <= 2 * np.pi - 1e-6))
    gap = np.where(interior, smallest, np.minimum(smallest, 2 * np.pi - turn))
    gamma = 2.0 * np.arcsin(np.clip(np.cos(tilt) * np.sin(np.clip(gap, 0.0, np.pi) / 2.0), 0.0, 1.0))
    return np.where(embedded & (tilt < np.pi / 2 - 1e-6), np.sin(np.minimum(gamma, np.pi / 2)), 0.0)


def _edge_clearance(mesh: Mesh, edges: np.ndarray) -> np.ndarray:
    """(len(edges),) the edge factor of :func:`face_clearance`: 1 on a boundary edge or where the
    half-planes of its two faces meet at 90 deg or more, else the sine of their angle; 0 on an
    edge with more than two faces or a degenerate one."""
    V, F, E, EF, FE = mesh.V, mesh.F, mesh.edges, mesh.edge_faces, mesh.face_edges
    out = np.ones(edges.size)
    many = mesh.faces_per_edge[edges] > 2
    inner = np.flatnonzero((EF[edges, 1] >= 0) & ~many)
    e_id = edges[inner]
    a, e = V[E[e_id, 0]], V[E[e_id, 1]] - V[E[e_id, 0]]
    e_len = np.sqrt(np.einsum("ij,ij->i", e, e))
    e = np.divide(e, e_len[:, None], out=np.zeros_like(e), where=e_len[:, None] > 0)
    t = []
    for side in (0, 1):
        f = EF[e_id, side]
        opposite = F[f, (np.argmax(FE[f] == e_id[:, None], axis=1) + 2) % 3]  # the corner off the edge
        x = V[opposite] - a
        x = x - np.einsum("ij,ij->i", x, e)[:, None] * e
        x_len = np.sqrt(np.einsum("ij,ij->i", x, x))
        t.append(np.divide(x, x_len[:, None], out=np.zeros_like(x), where=x_len[:, None] > 0))
    cos = np.einsum("ij,ij->i", t[0], t[1])
    fine = (e_len > 0) & (np.einsum("ij,ij->i", t[0], t[0]) > 0) & (np.einsum("ij,ij->i", t[1], t[1]) > 0)
    out[inner] = np.where(fine, np.where(cos <= 0.0, 1.0, np.sqrt(np.clip(1.0 - cos * cos, 0.0, 1.0))), 0.0)
    out[many] = 0.0
    return out
