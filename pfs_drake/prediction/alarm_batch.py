"""The classifier's fast path vectorised over obstacles (numpy over the obstacle
axis): the swept maxima (46)-(47) or the time-consistent interval, F_a (48)-(51),
the distance (30) and its exact derivatives (docs/equations.md 2.4) for k
obstacles of the same vertex count at once.

It evaluates, obstacle by obstacle, the formulas of the scalar fast path
(`alarm_closed_form.alarm`, `distance.polygon_distance`,
`distance.distance_derivatives`) with the same tie-breaks (first maximum,
first minimum) and the same thresholds (`REST_SPEED`, `PARALLEL_SINE_TOL`,
`_CONTACT_TOL`); tests/test_alarm_batch.py compares the two, and the paper's
programs, on random cases. Points are complex numbers x + iy: a rotation is
one product and Re(conj(a) p) = a_x p_x + a_y p_y is a dot product in the
scalar code's order of operations, so the two agree to a few ulps (the
scalar code poses polygons by matrix products, which may round differently).

Units: lengths in metres, times in seconds, velocities in m/s.
"""

from __future__ import annotations

import math

import numpy as np

from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.prediction.alarm_closed_form import _CONTACT_TOL, REST_SPEED
from pfs_drake.prediction.alarm_common import PARALLEL_SINE_TOL

_min = np.minimum.reduce
_max = np.maximum.reduce


class RobotPose:
    """The robot footprint posed at r(s): what every obstacle's evaluation
    shares, computed once per tick.

    Attributes:
        polygon: the posed `ConvexPolygon` [m].
        xy: r(s), (2,) [m].
        tangent: dr_xy/ds, the horizontal part of the unit tangent, (2,) [-].
        f: body yaw per metre of path [rad/m].
        rx, ry, tx, ty: the entries of `xy` and `tangent` as Python floats
            (the scalar path reads these; the arrays are formed on first use).
        Vc, Ac_bar, b: for the vectorised path, the posed vertices x + iy
            [m], the conjugated unit edge normals and the offsets [m] (formed
            on first use: the scalar path does not need them).
    """

    __slots__ = ("polygon", "rx", "ry", "tx", "ty", "f", "_xy", "_tangent", "_complex")

    def __init__(self, polygon: ConvexPolygon, xy, tangent, f: float):
        self.polygon, self.f = polygon, f
        rx, ry = xy
        tx, ty = tangent
        self.rx, self.ry, self.tx, self.ty = float(rx), float(ry), float(tx), float(ty)
        self._xy = self._tangent = self._complex = None

    @property
    def xy(self) -> np.ndarray:
        if self._xy is None:
            self._xy = np.array([self.rx, self.ry])
        return self._xy

    @property
    def tangent(self) -> np.ndarray:
        if self._tangent is None:
            self._tangent = np.array([self.tx, self.ty])
        return self._tangent

    def _forms(self):
        if self._complex is None:
            p = self.polygon
            self._complex = (
                _c(p.vertices),
                _c(p.A).conj(),
                complex(self.rx, self.ry),
                complex(self.tx, self.ty),
            )
        return self._complex

    @property
    def Vc(self) -> np.ndarray:
        return self._forms()[0]

    @property
    def Ac_bar(self) -> np.ndarray:
        return self._forms()[1]

    @property
    def b(self) -> np.ndarray:
        return self.polygon.b

    @property
    def xyc(self) -> complex:
        return self._forms()[2]

    @property
    def tc(self) -> complex:
        return self._forms()[3]


def robot_pose(path, footprint: ConvexPolygon, s: float) -> RobotPose:
    """The `RobotPose` of `footprint` at arc length `s` [m] of `path`."""
    q = path.point(s)
    xy = (q.x, q.y)
    return RobotPose(footprint.posed(q.theta, xy), xy, (q.tx, q.ty), q.f)


class ObstacleGroup:
    """Obstacles sharing a footprint's vertex count, evaluated together.

    Args:
        robot: the robot footprint in its body frame (m_r vertices).
        footprints: the obstacles' footprints in their body frames, all with
            the same number of vertices m_o.
    """

    def __init__(self, robot: ConvexPolygon, footprints: list[ConvexPolygon]):
        m = footprints[0].num_vertices
        if any(p.num_vertices != m for p in footprints):
            raise ValueError("ObstacleGroup: footprints must share a vertex count")
        self.k, self.m = len(footprints), m
        self.m_r = m_r = robot.num_vertices
        self._V = np.stack([_c(p.vertices) for p in footprints])  # (k, m)
        self._Abar = np.stack([_c(p.A) for p in footprints]).conj()
        self._b = np.stack([p.b for p in footprints])
        self._rows = np.arange(self.k)
        # The witness candidates of `distance._closest_pair` as indices into
        # the concatenated vertices [robot (m_r), obstacle (m_o)], for each
        # separating face `best` (robot faces 0..m_r-1, then obstacle faces)
        # and support vertex j of the other polygon: P's vertices i, i + 1
        # and Q's vertices j - 1, j, j + 1 (P owns the face, Q the vertex).
        mq = max(m_r, m)
        table = np.zeros((m_r + m, mq, 5), dtype=np.intp)
        for best in range(m_r + m):
            side1 = best >= m_r
            i = best - m_r if side1 else best
            mP, baseP = (m, m_r) if side1 else (m_r, 0)
            mQ, baseQ = (m_r, 0) if side1 else (m, m_r)
            for j in range(mq):
                jj = min(j, mQ - 1)
                table[best, j] = [
                    baseP + i,
                    baseP + (i + 1) % mP,
                    baseQ + (jj - 1) % mQ,
                    baseQ + jj,
                    baseQ + (jj + 1) % mQ,
                ]
        self._table = table
        self._first = np.arange(5) == 0  # candidate 0: Q's vertex on P's edge

    def evaluate(
        self,
        pose: RobotPose,
        v: float,
        E: np.ndarray,
        lambda_alarm: float,
        mu_alarm: float,
        time_consistent: bool,
    ) -> np.ndarray:
        """(k, 6) `ObstacleAlarm` rows [F_a, lambda_max, mu_max, d, dd/ds, dd/dt].

        Args:
            pose: the robot's pose this tick.
            v: the robot's path speed [m/s].
            E: (k, 8) C-contiguous float64 estimates [x, y, vx, vy, ax, ay,
                yaw, yaw_rate] (SI), all finite.
            lambda_alarm, mu_alarm: horizons [s].
            time_consistent: the time-consistent rule instead of the paper's.
        """
        with np.errstate(all="ignore"):  # inf/nan of branches not selected
            return self._evaluate(pose, v, E, lambda_alarm, mu_alarm, time_consistent)

    def _evaluate(self, pose, v, E, la, ma, time_consistent):
        k, rows, m_r = self.k, self._rows, self.m_r
        Ec = E.view(np.complex128)  # (k, 4): p, V_o, acceleration, (yaw, rate)
        p, V_o = Ec[:, 0], Ec[:, 1]
        yaw, w_o = E[:, 6], E[:, 7]
        c, sn = np.cos(yaw), np.sin(yaw)
        rot = (c + 1j * sn)[:, None]
        # ConvexPolygon.posed: vertices R v + p, normals R a, offsets b + (R a).p;
        # the normals are kept conjugated (Ao_bar), as the dot products use them.
        O = self._V * rot + p[:, None]  # (k, m)
        Ao_bar = self._Abar * (c - 1j * sn)[:, None]
        bo = self._b + (Ao_bar * p[:, None]).real
        R, Ar_bar, br = pose.Vc, pose.Ac_bar, pose.b
        # Separating axes: robot face i: min_j a_i . o_j - b_i (k, m_r);
        # obstacle face i: min_j a_i . r_j - b_i (k, m_o); robot faces first.
        Sr = (Ar_bar[:, None] * O[:, None, :]).real
        So = (Ao_bar[:, :, None] * R).real
        J = np.concatenate([Sr.argmin(axis=2), So.argmin(axis=2)], axis=1)
        gaps = np.concatenate([_min(Sr, axis=2) - br, _min(So, axis=2) - bo], axis=1)

        V_r = v * pose.tc
        if time_consistent:
            lam, mu, F_a = self._time_consistent(V_r, V_o, Ao_bar, Ar_bar, gaps, la, ma)
        else:
            lam, mu, F_a = self._paper(V_r, V_o, O, R, Ao_bar, Ar_bar, gaps, la, ma)

        # Distance: the face of largest gap (first maximum) with its support
        # vertex, then `_closest_pair`'s five candidates at once.
        best = gaps.argmax(axis=1)
        gap = gaps[rows, best]
        side1 = best >= m_r
        G = np.empty((k, m_r + self.m), dtype=complex)
        G[:, :m_r] = R
        G[:, m_r:] = O
        G = G[rows[:, None], self._table[best, J[rows, best]]]  # (k, 5)
        # (point, segment start, segment end) of each candidate, in order.
        Pp, Sa, Sb = G[:, [3, 0, 1, 0, 1]], G[:, [0, 2, 2, 3, 3]], G[:, [1, 3, 3, 4, 4]]
        e = Sb - Sa
        u = (e.conj() * (Pp - Sa)).real / (e.conj() * e).real
        C = np.where(u <= 0.0, Sa, np.where(u >= 1.0, Sb, Sa + u * e))
        D = Pp - C
        d2 = (D.conj() * D).real
        kb = d2.argmin(axis=1)
        on_P = np.where(self._first, C, Pp)[rows, kb]
        on_Q = np.where(self._first, Pp, C)[rows, kb]
        x_s = np.where(side1, on_Q, on_P)  # P is the robot on side 0
        y_s = np.where(side1, on_P, on_Q)
        dist = np.sqrt(d2[rows, kb])
        n = (x_s - y_s) / dist
        apart = gap > 0.0
        if not apart.all():
            # Penetration: side 0, robot face i crossed by obstacle vertex j:
            # n = -a_i, y* = o_j, x* = y* + gap n; side 1, obstacle face i by
            # robot vertex j: n = a_i, x* = r_j, y* = x* - gap n.
            i = np.where(side1, best - m_r, best)
            face = np.where(
                side1,
                Ao_bar[rows, np.minimum(i, self.m - 1)],
                -Ar_bar[np.minimum(i, m_r - 1)],
            ).conj()
            q = G[:, 3]  # Q's support vertex j
            x_s = np.where(apart, x_s, np.where(side1, q, q + gap * face))
            y_s = np.where(apart, y_s, np.where(side1, q - gap * face, q))
            n = np.where(apart, n, face)
            dist = np.where(apart, dist, 0.0)
        # Exact derivatives (`distance_derivatives`), with k x w = i w.
        nc = n.conj()
        dd_ds = (nc * (pose.tc + pose.f * (1j * (x_s - pose.xyc)))).real
        dd_dt = -(nc * (V_o + w_o * (1j * (y_s - p)))).real
        out = np.empty((k, 6))
        out[:, 0] = F_a
        out[:, 1] = lam
        out[:, 2] = mu
        out[:, 3] = dist
        out[:, 4] = dd_ds
        out[:, 5] = dd_dt
        return out

    def _overlap(self, w, Ao_bar, Ar_bar, gaps):
        """`_overlap_times` over the obstacle axis: (lo, hi, empty) of
        {t : t w in D}, D = P_o (+) (-P_r), with the rows g = N . w (obstacle
        faces, then robot faces with a minus sign) and offsets h = -gaps."""
        m_r = self.m_r
        g = np.concatenate(
            [(Ao_bar * w[:, None]).real, -(Ar_bar * w[:, None]).real], axis=1
        )
        h = -np.concatenate([gaps[:, m_r:], gaps[:, :m_r]], axis=1)
        ratio = h / g
        hi = _min(np.where(g > 0.0, ratio, math.inf), axis=1)
        lo = _max(np.where(g < 0.0, ratio, -math.inf), axis=1)
        empty = np.any((g == 0.0) & (h < -_CONTACT_TOL), axis=1)
        crossed = lo > hi
        empty |= crossed & ((lo - hi) * np.abs(w) > 2.0 * _CONTACT_TOL)
        mid = 0.5 * (lo + hi)
        return np.where(crossed, mid, lo), np.where(crossed, mid, hi), empty

    def _paper(self, V_r, V_o, O, R, Ao_bar, Ar_bar, gaps, la, ma):
        speed_r = math.hypot(V_r.real, V_r.imag)
        if speed_r < REST_SPEED:
            V_r, speed_r = 0j, 0.0
        speed_o = np.hypot(V_o.real, V_o.imag)
        rest_o = speed_o < REST_SPEED
        if rest_o.any():
            V_o = np.where(rest_o, 0j, V_o)
            speed_o = np.where(rest_o, 0.0, speed_o)
        cross = (V_r.conjugate() * V_o).imag  # r_x o_y - r_y o_x
        general = np.abs(cross) > PARALLEL_SINE_TOL * speed_r * speed_o
        # (lambda, mu) = M^{-1} d with M = [V_r, -V_o] (see `swept_maxima`):
        # the rows of M^{-1} are i V_o / -cross and i V_r / -cross; the
        # maxima are max over obstacle vertices minus min over robot ones.
        inv_det = -1.0 / cross
        L = np.empty((self.k, 2, 1), dtype=complex)
        L[:, 0, 0] = (1j * V_o * inv_det).conj()
        L[:, 1, 0] = (1j * V_r * inv_det).conj()
        lm = _max((L * O[:, None, :]).real, axis=2) - _min((L * R).real, axis=2)
        lam, mu = lm[:, 0], lm[:, 1]
        F_a = general & (0.0 < lam) & (lam <= la) & (0.0 < mu) & (mu <= ma)
        F_a = F_a.astype(float)
        if general.all():
            return lam, mu, F_a
        # Parallel velocities or a body at rest: the strips' overlap interval
        # along the moving body's direction (both at rest: w = 0).
        moving_r = speed_r > 0.0
        if moving_r:
            w = np.full(self.k, V_r / speed_r)
        else:
            w = np.where(speed_o > 0.0, V_o / speed_o, 0j)
        lo, hi, empty = self._overlap(w, Ao_bar, Ar_bar, gaps)
        lam_s = np.full(self.k, math.inf)
        mu_s = np.full(self.k, math.inf)
        if moving_r:  # lambda in I / |V_r| while the obstacle is at rest
            lam_s = np.where(speed_o == 0.0, hi / speed_r, lam_s)
        else:  # robot at rest: mu = -s / |V_o|
            mu_s = np.where(speed_o > 0.0, -lo / speed_o, mu_s)
        lam_s = np.where(empty, -math.inf, lam_s)
        mu_s = np.where(empty, -math.inf, mu_s)
        return np.where(general, lam, lam_s), np.where(general, mu, mu_s), F_a

    def _time_consistent(self, V_r, V_o, Ao_bar, Ar_bar, gaps, la, ma):
        lo, hi, empty = self._overlap(V_r - V_o, Ao_bar, Ar_bar, gaps)
        t_exit = np.where(empty, -math.inf, hi)
        t_enter = np.where(empty, math.inf, lo)
        future = ~empty & (t_exit > 0.0)
        ttc = np.where(future, np.maximum(t_enter, 0.0), math.inf)
        return t_exit, t_exit.copy(), (ttc <= min(la, ma)).astype(float)


def _c(xy: np.ndarray) -> np.ndarray:
    """(n, 2) points as (n,) complex x + iy."""
    return np.ascontiguousarray(xy, dtype=float).view(np.complex128)[..., 0]


__all__ = ["ObstacleGroup", "RobotPose", "robot_pose"]
