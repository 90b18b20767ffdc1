"""The fixed path r(s), parametrised by arc length (docs/equations.md section 2).

A path is built from planar waypoints as a quintic (C4) interpolating spline,
lifted onto a terrain `z = h(x, y)` (flat by default), and re-parametrised by its
3-D arc length `s` so that `|r'(s)| = 1`. Everything is in SI units: metres for
lengths, radians for angles; `'` is d/ds.

The re-parametrisation is done once, at construction: the lifted curve is
sampled at (nearly) uniform arc-length steps by inverting its arc-length
function (Gauss-Legendre quadrature plus Newton steps), and a quintic spline in
`s` is fitted through those samples. Quintic, so that the curvature `kappa(s)` is
C2 and `f'(s)`, which enters `a(s) = I_c f f'`, is continuous.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.interpolate import BSpline, PPoly, RectBivariateSpline, make_interp_spline

# Arc-length resampling step [m]; with quintic interpolation the speed error
# | |r'(s)| - 1 | is below 1e-9 for paths with curvature radii above ~0.1 m.
_RESAMPLE_STEP = 0.005
_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(6)
_TWO_PI = 2.0 * math.pi
# How many distinct arc lengths `Path.point` remembers (a run logs one per
# control tick: the case study 1,204, a campaign run up to ~3,400); ~200
# bytes each.
_POINT_MEMO_SIZE = 4096


class PathPoint(NamedTuple):
    """Scalar path quantities at one s, for per-tick code (see `Path.point`).

    x, y, z [m]; tx, ty: horizontal components of the unit tangent [-];
    theta: body yaw [rad]; f = theta' [rad/m]; f_prime [rad/m^2]; z_prime [-].
    """

    x: float
    y: float
    z: float
    tx: float
    ty: float
    theta: float
    f: float
    f_prime: float
    z_prime: float


class Terrain:
    """A height field `z = h(x, y)` [m]; subclasses give height and gradient."""

    def height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Terrain height at (x, y) [m]."""
        raise NotImplementedError

    def gradient(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(dh/dx, dh/dy) at (x, y) [dimensionless]."""
        raise NotImplementedError

    @property
    def is_flat(self) -> bool:
        """True when h is identically zero (the paper's flat-ground case)."""
        return False


class FlatTerrain(Terrain):
    """Flat ground, z = 0."""

    def height(self, x, y):
        return np.zeros_like(np.asarray(x, dtype=float))

    def gradient(self, x, y):
        zero = np.zeros_like(np.asarray(x, dtype=float))
        return zero, zero.copy()

    @property
    def is_flat(self) -> bool:
        return True


@dataclass(frozen=True)
class PlaneTerrain(Terrain):
    """An inclined plane `z = z0 + slope_x x + slope_y y`.

    Attributes:
        slope_x: dz/dx [dimensionless].
        slope_y: dz/dy [dimensionless].
        z0: height at the origin [m].
    """

    slope_x: float = 0.0
    slope_y: float = 0.0
    z0: float = 0.0

    def __post_init__(self):
        for name in ("slope_x", "slope_y", "z0"):
            if not np.isfinite(getattr(self, name)):
                raise ValueError(f"terrain.{name} must be finite")

    def height(self, x, y):
        return (
            self.z0
            + self.slope_x * np.asarray(x, float)
            + self.slope_y * np.asarray(y, float)
        )

    def gradient(self, x, y):
        ones = np.ones_like(np.asarray(x, dtype=float))
        return self.slope_x * ones, self.slope_y * ones


class GridTerrain(Terrain):
    """A height field sampled on a rectangular grid, interpolated bicubically.

    Args:
        x: (nx,) strictly increasing grid abscissae [m], nx >= 4.
        y: (ny,) strictly increasing grid ordinates [m], ny >= 4.
        z: (nx, ny) heights [m], z[i, j] at (x[i], y[j]).
    """

    def __init__(self, x, y, z):
        x, y, z = (np.asarray(v, dtype=float) for v in (x, y, z))
        if x.ndim != 1 or y.ndim != 1 or len(x) < 4 or len(y) < 4:
            raise ValueError("terrain grid: x and y need at least 4 points each")
        if z.shape != (len(x), len(y)):
            raise ValueError(
                f"terrain grid: z has shape {z.shape}, expected {(len(x), len(y))}"
            )
        if np.any(np.diff(x) <= 0) or np.any(np.diff(y) <= 0):
            raise ValueError("terrain grid: x and y must be strictly increasing")
        if not np.all(np.isfinite(z)):
            raise ValueError("terrain grid: z must be finite")
        self._spline = RectBivariateSpline(x, y, z, kx=3, ky=3)

    def height(self, x, y):
        return self._spline.ev(x, y)

    def gradient(self, x, y):
        return self._spline.ev(x, y, dx=1), self._spline.ev(x, y, dy=1)


class CallableTerrain(Terrain):
    """A height field from Python callables (for analytic terrains in code).

    Args:
        height: h(x, y) -> z [m], vectorised.
        gradient: (x, y) -> (dh/dx, dh/dy), vectorised.
    """

    def __init__(self, height, gradient):
        self._height, self._gradient = height, gradient

    def height(self, x, y):
        return np.asarray(self._height(np.asarray(x, float), np.asarray(y, float)))

    def gradient(self, x, y):
        gx, gy = self._gradient(np.asarray(x, float), np.asarray(y, float))
        return np.asarray(gx, float), np.asarray(gy, float)


class Path:
    """A smooth path r(s) = [x, y, z](s), 0 <= s <= length, with |r'(s)| = 1.

    Args:
        waypoints: (n, 2) planar waypoints [m], n >= 2, consecutive ones distinct.
        start_heading: optional heading at the first waypoint [rad].
        end_heading: optional heading at the last waypoint [rad].
        terrain: the surface the path lies on (default flat, z = 0).
        theta_offset: body orientation relative to the heading [rad]; the
            equations.md's default [choice] is 0 (body x-axis along the tangent).
        end_curvature: "zero" (default) makes the curvature vanish at both ends,
            so that a robot starting and stopping at rest sees no sudden turn;
            "free" uses not-a-knot end conditions (headings cannot be given then),
            which reproduces a sampled curve (e.g. a circle) most accurately.

    Queries take a scalar or an array of `s` [m] and are vectorised. Outside
    [0, length] the path continues as straight lines along the end tangents,
    so that a simulation overshooting the goal still has a defined geometry.
    """

    def __init__(
        self,
        waypoints,
        *,
        start_heading: float | None = None,
        end_heading: float | None = None,
        terrain: Terrain | None = None,
        theta_offset: float = 0.0,
        end_curvature: str = "zero",
    ):
        points = np.asarray(waypoints, dtype=float)
        if points.ndim != 2 or points.shape[1] != 2:
            raise ValueError(
                f"path.waypoints must be an (n, 2) array, got shape {points.shape}"
            )
        if len(points) < 2:
            raise ValueError(
                f"path.waypoints: need at least 2 waypoints, got {len(points)}"
            )
        if not np.all(np.isfinite(points)):
            raise ValueError("path.waypoints must be finite")
        chords = np.linalg.norm(np.diff(points, axis=0), axis=1)
        if np.any(chords < 1e-6):
            k = int(np.argmin(chords))
            raise ValueError(
                f"path.waypoints: waypoints {k} and {k + 1} are repeated "
                f"({points[k].tolist()})"
            )
        for name, value in (
            ("start_heading", start_heading),
            ("end_heading", end_heading),
        ):
            if value is not None and not np.isfinite(value):
                raise ValueError(f"path.{name} must be finite")
        if end_curvature not in ("zero", "free"):
            raise ValueError(
                f"path.end_curvature must be 'zero' or 'free', got {end_curvature!r}"
            )
        if end_curvature == "free" and (
            start_heading is not None or end_heading is not None
        ):
            raise ValueError(
                "path.end_curvature 'free' cannot be combined with "
                "start_heading/end_heading"
            )
        if end_curvature == "free" and len(points) < 6:
            raise ValueError(
                "path.end_curvature 'free' needs at least 6 waypoints, "
                f"got {len(points)}"
            )
        if not np.isfinite(theta_offset):
            raise ValueError("path.theta_offset must be finite")
        self.waypoints = points
        self.terrain = terrain if terrain is not None else FlatTerrain()
        self.theta_offset = float(theta_offset)

        planar = _fit_planar(points, chords, start_heading, end_heading, end_curvature)
        self._spline, self.length = _arc_length_spline(planar, self.terrain)
        self._d1 = self._spline.derivative(1)
        self._d2 = self._spline.derivative(2)
        self._d3 = self._spline.derivative(3)
        # Piecewise-polynomial copy of the spline for scalar queries in pure
        # Python (a per-tick cost: scipy's vectorised calls cost ~5 us each).
        pieces = [
            PPoly.from_spline(BSpline(self._spline.t, self._spline.c[:, i], 5))
            for i in range(3)
        ]
        self._pp_x = pieces[0].x.tolist()
        # Nested lists [interval][power][component] (built by one tolist():
        # converting them to tuples took half of the path's construction).
        self._pp_rows = (
            np.stack([pp.c for pp in pieces], axis=-1).transpose(1, 0, 2).tolist()
        )
        self._pp_last = len(self._pp_rows) - 1
        knots = np.linspace(0.0, self.length, max(int(self.length / 0.01), 50) + 1)
        t = self._d1(knots)
        self._heading_knots = knots
        self._heading_table = np.unwrap(np.arctan2(t[:, 1], t[:, 0]))
        self._heading_list = knots.tolist()
        self._heading_values = self._heading_table.tolist()
        # The last scalar query's (s, result) of `curvature_terms`: within
        # one control tick the classifier, the controller and the
        # integrator's first stage ask for the same s (a pure function of s,
        # so a hit returns the same floats). One tuple, assigned at once, so
        # a reader never sees an s with another s's result.
        self._last_terms = (None, None)
        # `point`'s results by s (the last `_POINT_MEMO_SIZE` distinct s):
        # the classifier poses the robot at every tick's s, and the log's
        # pose (`simulate.logged_pose`) asks for the same s of every row
        # after the run. A dict's get and set are atomic, as the tuple's
        # assignment: a reader never sees one s with another's result.
        self._points = {}

    def _horner(self, s: float):
        """(c, x, y, z, x1, y1, z1, x2, y2, x3, y3) at arc length s [m]: c
        = s clipped to [0, length], the position and its first three
        derivatives (the third only for x, y); beyond the ends the path
        continues straight (second and third derivatives 0, the position
        moved along the end tangent)."""
        s = float(s)
        c = min(max(s, 0.0), self.length)
        over = s - c
        i = min(max(bisect.bisect_right(self._pp_x, c) - 1, 0), self._pp_last)
        h = c - self._pp_x[i]
        # Horner for the value and three derivatives, highest power first,
        # unrolled over the three components (the same floating-point
        # operations, in the same order, as the vectorised evaluation's
        # reference loop; the first row only sets the value).
        rows = self._pp_rows[i]
        x, y, z = rows[0]
        x1 = y1 = z1 = x2 = y2 = x3 = y3 = 0.0
        for cx, cy, cz in rows[1:]:
            x3 = x3 * h + x2
            x2 = x2 * h + x1
            x1 = x1 * h + x
            x = x * h + cx
            y3 = y3 * h + y2
            y2 = y2 * h + y1
            y1 = y1 * h + y
            y = y * h + cy
            z1 = z1 * h + z
            z = z * h + cz
        x2, y2, x3, y3 = 2.0 * x2, 2.0 * y2, 6.0 * x3, 6.0 * y3
        if over != 0.0:
            x, y, z = x + over * x1, y + over * y1, z + over * z1
            x2 = y2 = x3 = y3 = 0.0
        return c, x, y, z, x1, y1, z1, x2, y2, x3, y3

    def point(self, s: float) -> PathPoint:
        """All scalar quantities at one arc length `s` [m] (fast, pure Python).

        Same values as the vectorised queries (to rounding), including the
        straight continuation outside [0, length].
        """
        s = float(s)
        found = self._points.get(s)
        # s == 0.0 is not memoised: -0.0 == 0.0, and the sign of a zero can
        # reach the result through h = c - x_i.
        if found is not None and s != 0.0:
            return found
        c, x, y, z, x1, y1, z1, x2, y2, x3, y3 = self._horner(s)
        # Powers as ** (C pow), not x * x: bit-identical to the vectorised form.
        den = x1**2 + y1**2
        num = x1 * y2 - y1 * x2
        dnum = x1 * y3 - y1 * x3
        dden = 2.0 * (x1 * x2 + y1 * y2)
        norm = math.sqrt(den + z1**2)
        raw = math.atan2(y1, x1)
        knots = self._heading_list
        j = min(max(bisect.bisect_right(knots, c) - 1, 0), len(knots) - 2)
        w = (c - knots[j]) / (knots[j + 1] - knots[j])
        ref = (1.0 - w) * self._heading_values[j] + w * self._heading_values[j + 1]
        heading = raw + _TWO_PI * round((ref - raw) / _TWO_PI)
        q = PathPoint(
            x,
            y,
            z,
            x1 / norm,
            y1 / norm,
            heading + self.theta_offset,
            num / den,
            (dnum * den - num * dden) / den**2,
            z1,
        )
        if s != 0.0:
            if len(self._points) >= _POINT_MEMO_SIZE:
                self._points.clear()
            self._points[s] = q
        # The same operations as `curvature_terms`: its answer at s too.
        self._last_terms = (s, (q.f, q.f_prime, z1))
        return q

    def curvature_terms(self, s: float) -> tuple[float, float, float]:
        """(f [rad/m], f' [rad/m^2], z' [-]) at one arc length `s` [m]: the
        three fields of `point(s)` that the path dynamics need, by the same
        floating-point operations (so bit-identical to them), without the
        tangent and heading (the integrator calls this at every stage)."""
        s = float(s)
        last_s, last = self._last_terms
        if s == last_s and s != 0.0:  # see `point`
            return last
        # `point`'s answer at s has these three fields, by the same
        # operations (the log's wheel columns ask for every tick's s after
        # the run, which the classifier posed the robot at).
        found = self._points.get(s)
        if found is not None and s != 0.0:
            return found.f, found.f_prime, found.z_prime
        _, _, _, _, x1, y1, z1, x2, y2, x3, y3 = self._horner(s)
        den = x1**2 + y1**2
        num = x1 * y2 - y1 * x2
        dnum = x1 * y3 - y1 * x3
        dden = 2.0 * (x1 * x2 + y1 * y2)
        terms = (num / den, (dnum * den - num * dden) / den**2, z1)
        self._last_terms = (s, terms)
        return terms

    def point_autodiff(self, s) -> PathPoint:
        """`point` for an AutoDiffXd arc length `s`: every field an AutoDiffXd
        carrying d/ds times the derivatives of `s` (the spline is evaluated in
        AutoDiffXd arithmetic, so f carries f', f' carries f'' and z' carries
        z'', exactly). Values equal `point(s.value())` to rounding; the
        interval, the clipping and the heading's 2 pi unwrapping are chosen by
        the value."""
        from pydrake.math import atan2 as ad_atan2
        from pydrake.math import sqrt as ad_sqrt

        value = float(s.value())
        c_value = min(max(value, 0.0), self.length)
        # Outside [0, L] the path continues straight: c is the clipped end.
        c = s if c_value == value else s * 0.0 + c_value
        over = s - c
        i = min(max(bisect.bisect_right(self._pp_x, c_value) - 1, 0), self._pp_last)
        h = c - self._pp_x[i]
        zero = h * 0.0
        r, d1, d2, d3 = ([zero, zero, zero] for _ in range(4))
        for row in self._pp_rows[i]:
            for k in range(3):
                d3[k] = d3[k] * h + d2[k]
                d2[k] = d2[k] * h + d1[k]
                d1[k] = d1[k] * h + r[k]
                r[k] = r[k] * h + row[k]
        d2 = [2.0 * x for x in d2]
        d3 = [6.0 * x for x in d3]
        if value != c_value:
            r = [r[k] + over * d1[k] for k in range(3)]
            d2 = [zero, zero, zero]
            d3 = [zero, zero, zero]
        den = d1[0] ** 2 + d1[1] ** 2
        num = d1[0] * d2[1] - d1[1] * d2[0]
        dnum = d1[0] * d3[1] - d1[1] * d3[0]
        dden = 2.0 * (d1[0] * d2[0] + d1[1] * d2[1])
        norm = ad_sqrt(den + d1[2] ** 2)
        raw = ad_atan2(d1[1], d1[0])
        j = min(
            max(bisect.bisect_right(self._heading_list, c_value) - 1, 0),
            len(self._heading_list) - 2,
        )
        w = (c_value - self._heading_list[j]) / (
            self._heading_list[j + 1] - self._heading_list[j]
        )
        ref = (1.0 - w) * self._heading_values[j] + w * self._heading_values[j + 1]
        heading = raw + 2.0 * math.pi * round((ref - raw.value()) / (2.0 * math.pi))
        return PathPoint(
            r[0],
            r[1],
            r[2],
            d1[0] / norm,
            d1[1] / norm,
            heading + self.theta_offset,
            num / den,
            (dnum * den - num * dden) / den**2,
            d1[2],
        )

    # -- raw derivatives, with the straight-line continuation outside [0, L] --
    def _split(self, s):
        s = np.asarray(s, dtype=float)
        clipped = np.clip(s, 0.0, self.length)
        return s, clipped, (s - clipped)

    def position(self, s) -> np.ndarray:
        """r(s) [m], shape s.shape + (3,)."""
        s, c, over = self._split(s)
        return self._spline(c) + over[..., None] * self._d1(c)

    def derivative(self, s) -> np.ndarray:
        """r'(s) (unit up to ~1e-9), shape s.shape + (3,)."""
        _, c, _ = self._split(s)
        return self._d1(c)

    def second_derivative(self, s) -> np.ndarray:
        """r''(s) [1/m]; zero outside [0, length]."""
        s, c, over = self._split(s)
        return np.where((over == 0)[..., None], self._d2(c), 0.0)

    def third_derivative(self, s) -> np.ndarray:
        """r'''(s) [1/m^2]; zero outside [0, length]."""
        s, c, over = self._split(s)
        return np.where((over == 0)[..., None], self._d3(c), 0.0)

    # -- geometric queries --
    def tangent(self, s) -> np.ndarray:
        """Unit tangent t(s), shape s.shape + (3,)."""
        d = self.derivative(s)
        return d / np.linalg.norm(d, axis=-1, keepdims=True)

    def heading(self, s) -> np.ndarray:
        """Heading psi(s) of the horizontal tangent, continuous (unwrapped) [rad]."""
        d = self.derivative(s)
        raw = np.arctan2(d[..., 1], d[..., 0])
        ref = np.interp(np.asarray(s, float), self._heading_knots, self._heading_table)
        return raw + 2.0 * np.pi * np.round((ref - raw) / (2.0 * np.pi))

    def curvature(self, s) -> np.ndarray:
        """Signed curvature dpsi/ds [rad/m] (positive turning left).

        On flat ground this is the usual signed curvature of the planar curve;
        on terrain it is the rate of change of the horizontal heading per metre
        of 3-D arc length.
        """
        d1, d2 = self.derivative(s), self.second_derivative(s)
        num = d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]
        return num / (d1[..., 0] ** 2 + d1[..., 1] ** 2)

    def curvature_derivative(self, s) -> np.ndarray:
        """d/ds of `curvature` [rad/m^2]."""
        d1, d2, d3 = (
            self.derivative(s),
            self.second_derivative(s),
            self.third_derivative(s),
        )
        num = d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]
        dnum = d1[..., 0] * d3[..., 1] - d1[..., 1] * d3[..., 0]
        den = d1[..., 0] ** 2 + d1[..., 1] ** 2
        dden = 2.0 * (d1[..., 0] * d2[..., 0] + d1[..., 1] * d2[..., 1])
        return (dnum * den - num * dden) / den**2

    def theta(self, s) -> np.ndarray:
        """Body orientation theta(s) = heading + theta_offset [rad]."""
        return self.heading(s) + self.theta_offset

    def f(self, s) -> np.ndarray:
        """f(s) = theta'(s) [rad/m]; the yaw rate is omega = f(s) v."""
        return self.curvature(s)

    def f_prime(self, s) -> np.ndarray:
        """f'(s) [rad/m^2]."""
        return self.curvature_derivative(s)

    def z(self, s) -> np.ndarray:
        """Height z(s) [m]."""
        return self.position(s)[..., 2]

    def z_prime(self, s) -> np.ndarray:
        """Slope z'(s) along the path [dimensionless]."""
        return self.derivative(s)[..., 2]

    def normal(self, s) -> np.ndarray:
        """Unit surface normal k(s) at r(s) (flat ground: e_z)."""
        p = self.position(s)
        gx, gy = self.terrain.gradient(p[..., 0], p[..., 1])
        n = np.stack([-gx, -gy, np.ones_like(gx)], axis=-1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    def frame(self, s) -> np.ndarray:
        """Path frame R(s) = [t, j, k] as columns, j = k x t; shape s.shape + (3, 3).

        t is projected onto the tangent plane so that R is exactly orthonormal.
        """
        k = self.normal(s)
        t = self.tangent(s)
        t = t - np.sum(t * k, axis=-1, keepdims=True) * k
        t /= np.linalg.norm(t, axis=-1, keepdims=True)
        j = np.cross(k, t)
        return np.stack([t, j, k], axis=-1)

    def body_rotation(self, s) -> np.ndarray:
        """World-from-body rotation: the path frame turned by theta_offset about k."""
        R = self.frame(s)
        c, sn = np.cos(self.theta_offset), np.sin(self.theta_offset)
        Rz = np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]])
        return R @ Rz

    def angular_rate(self, s, step: float = 1e-4) -> tuple[np.ndarray, np.ndarray]:
        """Body angular velocity per unit speed Omega(s) [rad/m], and Omega'(s).

        Omega' is in [rad/m^2].

        The body's angular velocity is omega = Omega(s) v and its angular
        acceleration Omega(s) sdd + Omega'(s) v^2 ((4)-(6) in docs/equations.md).
        On flat ground
        Omega = f(s) e_z exactly; on terrain it is the vee of R' R^T, with R'
        and Omega' from central differences of step `step` [m] (truncation
        error O(step^2), ~1e-8 relative for curvature radii above 1 m).
        """
        s = np.asarray(s, dtype=float)
        if self.terrain.is_flat:
            ez = np.zeros(s.shape + (3,))
            ez[..., 2] = 1.0
            return self.f(s)[..., None] * ez, self.f_prime(s)[..., None] * ez

        L = self.length

        def stencil(x):
            # Keep the difference inside [0, L]: beyond the ends the path is a
            # straight continuation whose frame does not turn, and a stencil
            # across an end would halve the rate there.
            lo, hi = np.clip(x - step, 0.0, L), np.clip(x + step, 0.0, L)
            return lo, hi, (hi - lo)[..., None]

        def omega(x):
            R = self.frame(x)
            lo, hi, span = stencil(x)
            dR = (self.frame(lo) - self.frame(hi)) / (-span[..., None])
            W = dR @ np.swapaxes(R, -1, -2)
            return np.stack([W[..., 2, 1], W[..., 0, 2], W[..., 1, 0]], axis=-1)

        x = np.clip(s, 0.0, L)
        Omega = omega(x)
        lo, hi, span = stencil(x)
        dOmega = (omega(hi) - omega(lo)) / span
        return Omega, dOmega

    def pose_2d(self, s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, y, theta) of the robot's body origin at r(s) [m, m, rad]."""
        p = self.position(s)
        return p[..., 0], p[..., 1], self.theta(s)

    def closest_arc_length(self, x: float, y: float) -> float:
        """The arc length s [m] of the point r(s) horizontally closest to (x, y)
        [m] (the straight continuations beyond the ends included).

        A seed from a table of r every <= 2 cm (the nearest row), then Newton
        on d/ds |(x, y) - r(s)|^2 / 2 = 0 with the spline's exact first and
        second derivatives; a step that would leave the seed's neighbourhood
        (+-2 table steps: a point farther from the path than its radius of
        curvature) stops at the seed's best. Meant for points within a few
        body lengths of the path (a robot tracking it): where two branches
        of the path are about as near, the table picks the nearer.
        """
        if not hasattr(self, "_closest_table"):
            n = max(int(np.ceil(self.length / 0.02)), 2) + 1
            grid = np.linspace(0.0, self.length, n)
            self._closest_table = (grid, self.position(grid)[:, :2])
        grid, table = self._closest_table
        k = int(np.argmin((table[:, 0] - x) ** 2 + (table[:, 1] - y) ** 2))
        step = grid[1] - grid[0]
        lo, hi = grid[k] - 2.0 * step, grid[k] + 2.0 * step
        if k == 0:
            lo = -np.inf  # beyond the start: the straight continuation
        if k == len(grid) - 1:
            hi = np.inf
        s = float(grid[k])
        for _ in range(20):
            _, px, py, _, x1, y1, _, x2, y2, _, _ = self._horner(s)
            dx, dy = x - px, y - py
            g = -(dx * x1 + dy * y1)
            h = x1 * x1 + y1 * y1 - (dx * x2 + dy * y2)
            if h <= 0.0:
                break  # farther than the radius of curvature: keep s
            s_new = min(max(s - g / h, lo), hi)
            done = abs(s_new - s) < 1e-12
            s = s_new
            if done:
                break
        return s

    def max_speed_error(self, num: int = 20001) -> float:
        """max | |r'(s)| - 1 | on a uniform grid of `num` points (quality check)."""
        s = np.linspace(0.0, self.length, num)
        return float(np.max(np.abs(np.linalg.norm(self._d1(s), axis=-1) - 1.0)))


def _fit_planar(points, chords, start_heading, end_heading, end_curvature) -> BSpline:
    """Quintic interpolant p(u) of the waypoints, u = cumulative chord length."""
    u = np.concatenate([[0.0], np.cumsum(chords)])
    if end_curvature == "free":
        return make_interp_spline(u, points, k=5)

    def end_conditions(heading):
        # Zero curvature at a free end (a natural-like quintic); a given heading
        # fixes the unit derivative direction and keeps the end curvature zero.
        if heading is None:
            return [(2, np.zeros(2)), (3, np.zeros(2))]
        return [(1, np.array([np.cos(heading), np.sin(heading)])), (2, np.zeros(2))]

    return make_interp_spline(
        u,
        points,
        k=5,
        bc_type=(end_conditions(start_heading), end_conditions(end_heading)),
    )


def _arc_length_spline(planar: BSpline, terrain: Terrain) -> tuple[BSpline, float]:
    """Resample the lifted curve at uniform arc length; fit r(s) (quintic)."""
    u_end = planar.t[-1]
    d_planar = planar.derivative(1)

    def lifted(u):
        p = planar(u)
        return np.column_stack([p, terrain.height(p[:, 0], p[:, 1])])

    def speed(u):
        p, dp = planar(u), d_planar(u)
        gx, gy = terrain.gradient(p[:, 0], p[:, 1])
        dz = gx * dp[:, 0] + gy * dp[:, 1]
        return np.sqrt(dp[:, 0] ** 2 + dp[:, 1] ** 2 + dz**2)

    def integral(u0, u1):
        # 6-point Gauss-Legendre on each sub-interval: exact for degree 11.
        mid, half = 0.5 * (u0 + u1), 0.5 * (u1 - u0)
        nodes = mid[:, None] + half[:, None] * _GAUSS_X[None, :]
        return half * (speed(nodes.ravel()).reshape(nodes.shape) @ _GAUSS_W)

    n_fine = max(int(np.ceil(u_end / 0.002)), 200)
    u_fine = np.linspace(0.0, u_end, n_fine + 1)
    S_fine = np.concatenate([[0.0], np.cumsum(integral(u_fine[:-1], u_fine[1:]))])
    length = float(S_fine[-1])

    n_samples = max(int(np.ceil(length / _RESAMPLE_STEP)), 20)
    s_samples = np.linspace(0.0, length, n_samples + 1)
    u = np.interp(s_samples, S_fine, u_fine)
    for _ in range(3):
        # Newton on S(u) = s, with S(u) = S(u_j) + integral from u_j to u.
        j = np.clip(np.searchsorted(u_fine, u, side="right") - 1, 0, n_fine - 1)
        S_u = S_fine[j] + integral(u_fine[j], u)
        u = np.clip(u - (S_u - s_samples) / speed(u), 0.0, u_end)
    u[0], u[-1] = 0.0, u_end
    return make_interp_spline(s_samples, lifted(u), k=5), length
