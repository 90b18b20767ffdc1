"""Convex polygons for robot and obstacle footprints (docs/equations.md section 2.4).

A `ConvexPolygon` holds both descriptions the paper uses: its vertices
(counter-clockwise) and its half-planes `A x <= b` (unit outward normals in the
rows of `A`). Lengths are in metres, angles in radians.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.spatial import ConvexHull, QhullError

# Vertices closer than this (m) are the same vertex; far below any footprint size.
_DUPLICATE_TOL = 1e-12


def rotation_2d(yaw: float) -> np.ndarray:
    """The 2x2 rotation matrix of angle `yaw` (rad)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s], [s, c]])


@dataclass(frozen=True, eq=False)
class ConvexPolygon:
    """A convex polygon in the plane, as vertices and as half-planes.

    Build it with `ConvexPolygon.from_vertices` or `ConvexPolygon.from_box`;
    the constructor is not meant to be called directly.

    Attributes:
        vertices: (n, 2) array, counter-clockwise, no repeats [m].
        A: (n, 2) array of unit outward normals; row i belongs to the edge
            from vertex i to vertex i+1.
        b: (n,) array of offsets [m], so the polygon is `{x : A x <= b}`.
    """

    vertices: np.ndarray
    A: np.ndarray
    b: np.ndarray

    @staticmethod
    def from_vertices(vertices, name: str = "polygon") -> ConvexPolygon:
        """A convex polygon from its vertices in any order [m].

        Duplicate vertices are removed; collinear points on an edge are
        dropped. Raises ValueError, naming `name`, for a non-finite,
        degenerate (zero area) or non-convex input.
        """
        points = np.asarray(vertices, dtype=float)
        if points.ndim != 2 or points.shape[1] != 2:
            raise ValueError(
                f"{name}: vertices must be an (n, 2) array, got shape {points.shape}"
            )
        if not np.all(np.isfinite(points)):
            raise ValueError(f"{name}: vertices must be finite, got {points.tolist()}")
        unique = []
        for p in points:
            if all(np.linalg.norm(p - q) > _DUPLICATE_TOL for q in unique):
                unique.append(p)
        points = np.array(unique)
        if len(points) < 3:
            raise ValueError(
                f"{name}: degenerate polygon: needs at least 3 distinct vertices, "
                f"got {len(points)}"
            )
        hull = _convex_hull(points)
        area = _signed_area(hull) if len(hull) >= 3 else 0.0
        scale = max(np.ptp(points, axis=0).max(), 1.0)
        if len(hull) < 3 or area <= 1e-12 * scale**2:
            raise ValueError(f"{name}: degenerate polygon (zero area)")
        # Every input point must be a hull vertex or lie on a hull edge;
        # otherwise the input described a non-convex shape.
        A, b = _half_planes(hull)
        slack = A @ points.T - b[:, None]
        on_boundary = np.any(np.abs(slack) <= 1e-9 * scale, axis=0)
        if not np.all(on_boundary):
            inner = points[~on_boundary].tolist()
            raise ValueError(
                f"{name}: non-convex polygon: vertices {inner} lie strictly inside "
                "the convex hull of the others"
            )
        return ConvexPolygon(vertices=hull, A=A, b=b)

    @staticmethod
    def from_box(length: float, width: float, name: str = "box") -> ConvexPolygon:
        """An axis-aligned rectangle `length` (x, m) by `width` (y, m), centred at 0."""
        if not (np.isfinite(length) and np.isfinite(width)):
            raise ValueError(f"{name}: box sides must be finite")
        if length <= 0 or width <= 0:
            raise ValueError(
                f"{name}: box sides must be positive, got length={length}, "
                f"width={width}"
            )
        hx, hy = 0.5 * length, 0.5 * width
        return ConvexPolygon.from_vertices(
            [[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]], name=name
        )

    @property
    def num_vertices(self) -> int:
        """Number of vertices (= number of half-planes)."""
        return len(self.vertices)

    @property
    def area(self) -> float:
        """Area [m^2]."""
        return _signed_area(self.vertices)

    @property
    def centroid(self) -> np.ndarray:
        """Area centroid [m]."""
        v = self.vertices
        w = np.roll(v, -1, axis=0)
        cross = v[:, 0] * w[:, 1] - w[:, 0] * v[:, 1]
        return ((v + w) * cross[:, None]).sum(axis=0) / (3.0 * cross.sum())

    @property
    def diameter(self) -> float:
        """Largest distance between two vertices [m] (delta_r of (69))."""
        diff = self.vertices[:, None, :] - self.vertices[None, :, :]
        return float(np.sqrt((diff**2).sum(axis=2)).max())

    @cached_property
    def _vertices_and_normals(self) -> np.ndarray:
        # Stacked so that posing rotates both in one product (the robot's
        # footprint is posed at every control tick: one call instead of two
        # saves ~2 us; each row's product is the same two-term dot product,
        # so the values equal the separate products to the bit, tested).
        return np.vstack([self.vertices, self.A])

    def posed(self, yaw: float, translation) -> ConvexPolygon:
        """This polygon rotated by `yaw` (rad) about the origin, then translated [m]."""
        R = rotation_2d(yaw)
        if type(translation) is tuple and len(translation) == 2:
            # The per-tick callers' (x, y): the same array without asarray's
            # dtype dispatch and the reshape.
            p = np.array(translation, dtype=float)
        else:
            p = np.asarray(translation, dtype=float).reshape(2)
        rotated = self._vertices_and_normals @ R.T
        n = len(self.vertices)
        A = rotated[n:]
        # Not the dataclass's __init__ (three object.__setattr__ calls of a
        # frozen dataclass): the same fields, set once.
        out = object.__new__(ConvexPolygon)
        out.__dict__.update(vertices=rotated[:n] + p, A=A, b=self.b + A @ p)
        return out

    def contains(self, point, tol: float = 0.0) -> bool:
        """Whether `point` [m] satisfies `A x <= b + tol`."""
        return bool(np.all(self.A @ np.asarray(point, float) <= self.b + tol))


def _signed_area(vertices: np.ndarray) -> float:
    x, y = vertices[:, 0], vertices[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _convex_hull(points: np.ndarray) -> np.ndarray:
    """The hull vertices, counter-clockwise, collinear points dropped; empty
    when the points are collinear (Qhull cannot build a 2-D hull).

    Qhull (`scipy.spatial.ConvexHull`) lists a 2-D hull counter-clockwise from
    an arbitrary vertex; the list is rotated to start at the lexicographically
    smallest vertex (least x, then least y) so that the half-plane order, and
    with it every downstream number, does not depend on Qhull's choice.
    """
    try:
        hull = ConvexHull(points)
    except QhullError:
        return np.empty((0, 2))
    vertices = points[hull.vertices]
    first = np.lexsort((vertices[:, 1], vertices[:, 0]))[0]
    return np.roll(vertices, -first, axis=0)


def _half_planes(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    edges = np.roll(vertices, -1, axis=0) - vertices
    normals = np.column_stack([edges[:, 1], -edges[:, 0]])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return normals, np.einsum("ij,ij->i", normals, vertices)
