"""Plane geometry of a scene import: polylines (arc length, projection,
crop, resampling, distances), the waypoint fit of a route and the convex
footprints of recorded shapes. Plain numpy; lengths in metres, angles in
radians, polylines as (n, 2) arrays of vertices.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pfs_drake.model.path import Path

# Waypoint spacings tried for the fit, coarsest first [m]: a coarser spacing
# is a smoother quintic (fewer knots to wiggle through the route's
# resampling noise), a finer one follows tighter turns.
FIT_SPACINGS = (10.0, 5.0, 2.5, 1.25)
# The first spacing whose fit error is within this is taken [m]: a
# twentieth of the ~1 m a car keeps to a lane's edge, far below the
# recorded positions' own noise (NGSIM ~0.5 m).
FIT_TOLERANCE = 0.05
# Above this the fit is refused [m]: a fifth of that margin; a path further
# off the lane centre than that puts the ego on the lane marking.
FIT_BOUND = 0.2
# Points sampled per metre of the fitted path when measuring its error: the
# spline between samples 0.1 m apart bends by ~kappa d^2 / 8 < 1 mm at the
# route's curvatures (< 0.5 1/m), so the sampled maximum is within 1 mm.
FIT_SAMPLES_PER_M = 10
# A circle becomes the regular polygon with this many sides around it.
CIRCLE_SIDES = 16


def arc_lengths(polyline: np.ndarray) -> np.ndarray:
    """(n,) cumulative arc length of the vertices [m], starting at 0."""
    steps = np.linalg.norm(np.diff(polyline, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)])


def point_at(polyline: np.ndarray, s: float) -> np.ndarray:
    """The point at arc length `s` [m] along `polyline` (clamped to its ends)."""
    cum = arc_lengths(polyline)
    return np.array(
        [np.interp(s, cum, polyline[:, 0]), np.interp(s, cum, polyline[:, 1])]
    )


def _segment_distances(points: np.ndarray, polyline: np.ndarray):
    """(distance (m,), arc length of the closest point (m,)) from each point
    to the polyline; chunked so that memory stays ~10^6 floats."""
    a, b = polyline[:-1], polyline[1:]
    d = b - a
    length2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    cum = arc_lengths(polyline)
    dist = np.empty(len(points))
    where = np.empty(len(points))
    chunk = max(1, 1_000_000 // max(len(a), 1))
    for i in range(0, len(points), chunk):
        p = points[i : i + chunk, None, :]
        u = np.clip(np.einsum("ijk,jk->ij", p - a, d) / length2, 0.0, 1.0)
        closest = a + u[..., None] * d
        r = np.linalg.norm(p - closest, axis=2)
        k = np.argmin(r, axis=1)
        rows = np.arange(len(k))
        dist[i : i + chunk] = r[rows, k]
        where[i : i + chunk] = cum[k] + u[rows, k] * np.sqrt(length2[k])
    return dist, where


def distances_to_polyline(points, polyline) -> np.ndarray:
    """(m,) distance of each point of `points` (m, 2) to `polyline` [m]."""
    return _segment_distances(np.asarray(points, float), np.asarray(polyline, float))[0]


def project(polyline, point) -> tuple[float, float]:
    """(arc length [m] of the closest point of `polyline` to `point`, its
    distance [m])."""
    dist, where = _segment_distances(
        np.asarray(point, float)[None, :], np.asarray(polyline, float)
    )
    return float(where[0]), float(dist[0])


def crop(polyline, s0: float, s1: float) -> np.ndarray:
    """The part of `polyline` between arc lengths s0 < s1 [m]: the
    interpolated end points and the vertices strictly between them."""
    polyline = np.asarray(polyline, float)
    cum = arc_lengths(polyline)
    if not 0.0 <= s0 < s1 <= cum[-1] + 1e-9:
        raise ValueError(f"crop: need 0 <= {s0} < {s1} <= {cum[-1]}")
    inner = polyline[(cum > s0) & (cum < s1)]
    return np.vstack([point_at(polyline, s0), inner, point_at(polyline, s1)])


def resample(polyline, spacing: float) -> np.ndarray:
    """Points every ~`spacing` metres along `polyline` (the spacing shrunk
    to a whole number of steps), both ends included."""
    cum = arc_lengths(np.asarray(polyline, float))
    n = max(1, math.ceil(cum[-1] / spacing - 1e-9))
    s = np.linspace(0.0, cum[-1], n + 1)
    return np.column_stack(
        [np.interp(s, cum, polyline[:, 0]), np.interp(s, cum, polyline[:, 1])]
    )


@dataclass(frozen=True)
class PathFit:
    """The waypoints of a route and how far the project's path through them
    strays from it: `error` [m] is the largest distance between the fitted
    path and the route polyline, both ways (the path sampled every 0.1 m to
    the polyline, the polyline's vertices to the sampled path), so neither
    a bulge nor a cut corner hides; `spacing` [m] the waypoint spacing."""

    waypoints: np.ndarray
    error: float
    spacing: float
    length: float


def path_fit_error(path: Path, polyline: np.ndarray) -> float:
    """The two-way largest distance [m] between `path` and `polyline`."""
    n = max(int(path.length * FIT_SAMPLES_PER_M), 10) + 1
    samples = path.position(np.linspace(0.0, path.length, n))[:, :2]
    there = distances_to_polyline(samples, polyline).max()
    back = distances_to_polyline(polyline, samples).max()
    return float(max(there, back))


def fit_path(
    polyline,
    spacings=FIT_SPACINGS,
    tolerance: float = FIT_TOLERANCE,
    bound: float = FIT_BOUND,
) -> PathFit:
    """Waypoints for `pfs_drake.model.path.Path` (end_curvature "zero", the
    project's default) that follow `polyline`: the coarsest spacing of
    `spacings` whose fit error is within `tolerance`, else the best one.

    Raises ValueError when even the best fit strays more than `bound` [m].
    """
    polyline = np.asarray(polyline, float)
    best = None
    for spacing in spacings:
        waypoints = resample(polyline, spacing)
        if len(waypoints) < 2:
            continue
        path = Path(waypoints)
        fit = PathFit(waypoints, path_fit_error(path, polyline), spacing, path.length)
        if best is None or fit.error < best.error:
            best = fit
        if fit.error <= tolerance:
            break
    if best is None or best.error > bound:
        error = float("nan") if best is None else best.error
        raise ValueError(
            f"the path through the route's waypoints strays {error:.3g} m from the "
            f"route's centre line, more than the bound {bound:g} m"
        )
    return best


def rectangle_corners(length, width, center=(0.0, 0.0), orientation=0.0):
    """(4, 2) counter-clockwise corners [m] of a `length` x `width`
    rectangle centred at `center`, its length along `orientation` [rad]."""
    c, s = math.cos(orientation), math.sin(orientation)
    half = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]) * np.array(
        [length / 2.0, width / 2.0]
    )
    rotation = np.array([[c, -s], [s, c]])
    return half @ rotation.T + np.asarray(center, float)


def circle_polygon(radius, center=(0.0, 0.0), sides: int = CIRCLE_SIDES):
    """(sides, 2) counter-clockwise vertices of the regular polygon around
    the circle (its edges tangent to it: it contains the circle, and its
    vertices are radius / cos(pi / sides) from the centre, 2 % further
    for 16 sides)."""
    r = radius / math.cos(math.pi / sides)
    a = 2.0 * math.pi * (np.arange(sides) + 0.5) / sides
    return np.column_stack([r * np.cos(a), r * np.sin(a)]) + np.asarray(center, float)


def convex_hull(points) -> np.ndarray:
    """Counter-clockwise convex hull of `points` (Andrew's monotone chain),
    without collinear vertices."""
    pts = sorted(set(map(tuple, np.asarray(points, float).tolist())))
    if len(pts) < 3:
        return np.asarray(pts, float)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    def chain(seq):
        out = []
        for p in seq:
            while len(out) >= 2 and cross(out[-2], out[-1], p) <= 0:
                out.pop()
            out.append(p)
        return out

    lower, upper = chain(pts), chain(reversed(pts))
    return np.asarray(lower[:-1] + upper[:-1], float)


def wrap_angle(angle: float) -> float:
    """`angle` [rad] wrapped to (-pi, pi]."""
    return math.pi - (math.pi - angle) % (2.0 * math.pi)
