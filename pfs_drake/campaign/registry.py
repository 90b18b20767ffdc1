"""The scenario family registry: every campaign family declared once.

A family (`Family`) is its name, a one-line doc, whether the nominal plan
collides by construction, the parameters its obstacles are made from (each a
`ParamDecl`: name, unit, the `FamilyConfig` range it lies in, one-line doc)
and `make`, the one function that makes its obstacles from those parameters.
Both users of a family go through it:

* generation (`campaign.families`) with `DrawnValues`: each parameter is
  drawn uniformly in its declared range from the scenario's seeded
  generator when `make` asks for it, so the draw order is `make`'s order of
  asking (the order generation has always drawn in: reordering the requests
  would change every generated scenario);
* falsification (`campaign.falsify`) with `VectorValues`: each parameter is
  read from the search's parameter vector, laid out as `parameters(fam)`
  lists them (the search box: one dimension per declared parameter, in the
  declared order, which the optimiser's seeded run depends on).

Every obstacle moves on a straight line and is at (or, with `offset`, beside)
the robot's nominal position p_c = r(s_n(t_c)) at its meeting time t_c: see
`campaign.families` for the families' geometry. An obstacle's footprint is a
box or a convex polygon (`footprint_parameters`): the generator draws its
vertex angles by rejection (`random_footprint`), the search spans the same
polygons by a rotation and angular gaps (`polygon_footprint`).

The two users keep their own round-off: generation has always used numpy's
trigonometry and added the `offset` to the finished obstacle, the search
math's and added it to the meeting point. numpy's arctan2 differs from
libm's in the last bit for ~8 % of inputs on AVX-512 machines, and the two
sums round differently, so each keeps its own (`Trig`, `place`, `finish`)
to reproduce its past output bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from pfs_drake.model.geometry import ConvexPolygon
from pfs_drake.scenario import ObstacleConfig

# Accepting a polygon takes ~0.8^-(n-1) draws (28 at the spec's limit of 16
# vertices): 10,000 fail with probability e^-350 there.
MAX_POLYGON_DRAWS = 10_000


@dataclass(frozen=True)
class Parameter:
    """One parameter of a family, resolved on a `FamilyConfig`: its name
    (prefixed by its obstacle's, e.g. "first_"), unit and range [lo, hi]
    (in that unit; the family config's)."""

    name: str
    unit: str
    lo: float
    hi: float
    integer: bool = False  # searched on the integers of [lo, hi]
    doc: str = field(default="", compare=False, repr=False)  # one line


# A declared range: a `FamilyConfig` field name (its [lo, hi]), a fixed
# (lo, hi), or a function of the family config giving (lo, hi).
Range = str | tuple | Callable


@dataclass(frozen=True)
class ParamDecl:
    """A family parameter as declared: name, unit, range and one-line doc.

    `range`: the `FamilyConfig` field holding [lo, hi] (e.g. "speed"), a
    fixed (lo, hi) (e.g. (-1, 1) for a sign: >= 0 is +1), or a function of
    the family config returning (lo, hi). `sign`: the parameter is a side,
    drawn as -1 or +1 by the generator and read by its sign from the
    search's vector."""

    name: str
    unit: str
    range: Range
    doc: str
    sign: bool = False

    def resolve(self, fam, prefix: str = "") -> Parameter:
        """The `Parameter` of this declaration on family config `fam`."""
        if isinstance(self.range, str):
            lo, hi = getattr(fam, self.range)
        elif callable(self.range):
            lo, hi = self.range(fam)
        else:
            lo, hi = self.range
        return Parameter(prefix + self.name, self.unit, lo, hi, doc=self.doc)


def _lower_half(fam):
    lo, hi = fam.t_c_fraction
    return lo, 0.5 * (lo + hi)


def _upper_half(fam):
    lo, hi = fam.t_c_fraction
    return 0.5 * (lo + hi), hi


SIGN = (-1.0, 1.0)
T_C = ParamDecl("t_c_fraction", "", "t_c_fraction", "meeting time t_c over T")
T_C_LOWER = ParamDecl("t_c_fraction", "", _lower_half, "t_c over T, lower half")
T_C_UPPER = ParamDecl("t_c_fraction", "", _upper_half, "t_c over T, upper half")
CROSSING = (
    T_C,
    ParamDecl("angle_deg", "deg", "angle_deg", "angle to the path at p_c"),
    ParamDecl("side", "", SIGN, "side it comes from (sign)", sign=True),
    ParamDecl("speed", "m/s", "speed", "speed at t_c"),
    ParamDecl("acceleration", "m/s^2", "acceleration", "acceleration along its line"),
)
OFFSET = (
    ParamDecl("offset", "m", "offset", "distance off the path at t_c"),
    ParamDecl("offset_sign", "", SIGN, "side of the path (sign)", sign=True),
)


def footprint_parameters(fam, prefix: str) -> list[Parameter]:
    """The footprint and offset parameters of one obstacle of family `fam`:
    the sides (a box's, or the axes of a polygon's ellipse, as in
    `families.random_footprint`); with `shape: polygon` or `mixed` the
    polygon's vertex count, rotation and angular gaps (and for `mixed` the
    choice box / polygon); with a declared `offset` its size and side."""
    out = [
        Parameter(f"{prefix}side_x", "m", *fam.size, doc="box side / ellipse axis x"),
        Parameter(f"{prefix}side_y", "m", *fam.size, doc="box side / ellipse axis y"),
    ]
    if fam.shape == "mixed":
        # >= 0: polygon
        out.append(Parameter(f"{prefix}polygon", "", -1.0, 1.0, doc="box or polygon"))
    if fam.shape in ("polygon", "mixed"):
        n_lo, n_hi = (int(v) for v in fam.polygon_vertices)
        out.append(
            Parameter(f"{prefix}vertices", "", n_lo, n_hi, integer=True, doc="vertices")
        )
        out.append(
            Parameter(f"{prefix}rotation_deg", "deg", 0.0, 360.0, doc="first vertex")
        )
        out += [
            Parameter(f"{prefix}gap_{i}", "", 0.0, 1.0, doc="angular gap share")
            for i in range(n_hi)
        ]
    if fam.offset[1] > 0:
        out += [d.resolve(fam, prefix) for d in OFFSET]
    return out


@dataclass(frozen=True)
class Family:
    """One campaign family, declared once.

    Attributes:
        name: the spec's `family` name.
        doc: one line.
        conflict: the nominal plan collides by construction.
        obstacles: ((prefix, motion parameters), ...), one per obstacle: its
            parameters are these, then its footprint's and offset's
            (`footprint_parameters`).
        extra: the family's own parameters, after the obstacles'.
        make: (fam, values, meeting) -> [(ObstacleConfig, path heading at its
            meeting point [rad], prefix)], asking `values` for every
            parameter by (prefixed) name; `meeting(fraction)` is (t_c [s],
            s_c [m], p_c [m], path heading theta_c [rad]).
    """

    name: str
    doc: str
    conflict: bool
    obstacles: tuple
    make: Callable
    extra: tuple = ()

    def parameters(self, fam) -> list[Parameter]:
        """The family's parameters on family config `fam`, in the search's
        order (the layout of a parameter vector)."""
        out = []
        for prefix, motion in self.obstacles:
            out += [d.resolve(fam, prefix) for d in motion]
            out += footprint_parameters(fam, prefix)
        return out + [d.resolve(fam) for d in self.extra]


@dataclass(frozen=True)
class Trig:
    """The trigonometry (angles in rad) of one user of the registry (see the
    module doc: generation numpy's, the search math's)."""

    cos: Callable
    sin: Callable
    atan2: Callable
    radians: Callable

    def unit(self, angle) -> np.ndarray:
        """The unit vector at `angle` [rad]."""
        return np.array([self.cos(angle), self.sin(angle)])

    def normal(self, theta) -> np.ndarray:
        """The path's left unit normal for heading `theta` [rad]."""
        return np.array([-self.sin(theta), self.cos(theta)])


NUMPY_TRIG = Trig(np.cos, np.sin, np.arctan2, np.deg2rad)
MATH_TRIG = Trig(math.cos, math.sin, math.atan2, math.radians)


def line_obstacle(name, footprint, p_c, u, t_c, speed, acc, trig) -> ObstacleConfig:
    """An obstacle on a straight line through p_c [m] at t_c [s] with speed
    `speed` [m/s] then and acceleration `acc` [m/s^2] along unit `u`."""
    u = np.asarray(u, dtype=float)
    offset = -speed * t_c + 0.5 * acc * t_c**2
    return ObstacleConfig(
        name=name,
        footprint=footprint,
        position=(np.asarray(p_c) + offset * u).tolist(),
        velocity=((speed - acc * t_c) * u).tolist(),
        acceleration=(acc * u).tolist(),
        yaw=float(trig.atan2(u[1], u[0])),
        yaw_rate=0.0,
    )


def _crossing(values, meeting, name: str, prefix: str, shift: float = 0.0):
    """A crossing obstacle at p_c at t_c + shift [s] (see `campaign.families`)."""
    trig = values.trig
    t_c, _, p_c, theta = meeting(values.get(f"{prefix}t_c_fraction"))
    side = values.sign(f"{prefix}side")
    angle = trig.radians(values.get(f"{prefix}angle_deg"))
    footprint = values.footprint(prefix)
    speed = values.get(f"{prefix}speed")
    acc = values.get(f"{prefix}acceleration")
    u = trig.unit(theta + side * angle)
    p_c = values.place(p_c, theta, prefix)
    o = line_obstacle(name, footprint, p_c, u, t_c + shift, speed, acc, trig)
    return o, theta, prefix


def _make_crossing(fam, values, meeting):
    return [_crossing(values, meeting, "crossing", "")]


def _make_two_crossings(fam, values, meeting):
    return [
        _crossing(values, meeting, "first", "first_"),
        _crossing(values, meeting, "second", "second_"),
    ]


def _make_near_miss(fam, values, meeting):
    # The shift is asked for first: generation has always drawn it first.
    shift = values.get("time_offset") * values.sign("offset_sign_t")
    return [_crossing(values, meeting, "near_miss", "", shift)]


def _along(name: str, direction: float, speed):
    """The maker of a family whose one obstacle moves along the path's
    tangent at p_c (`direction` +1: the robot's way, -1: towards it) with
    speed `speed(values, s_c [m], t_c [s])` [m/s], no acceleration."""

    def make(fam, values, meeting):
        trig = values.trig
        t_c, s_c, p_c, theta = meeting(values.get("t_c_fraction"))
        footprint = values.footprint("")
        v = speed(values, s_c, t_c)
        u = trig.unit(theta) if direction > 0 else -trig.unit(theta)
        p_c = values.place(p_c, theta, "")
        return [(line_obstacle(name, footprint, p_c, u, t_c, v, 0.0, trig), theta, "")]

    return make


REGISTRY = {
    f.name: f
    for f in (
        Family(
            "crossing",
            "one obstacle crossing the path through p_c at t_c",
            True,
            (("", CROSSING),),
            _make_crossing,
        ),
        Family(
            "two_crossings",
            "two crossings, t_c in the lower and upper halves of the range",
            True,
            (
                ("first_", (T_C_LOWER, *CROSSING[1:])),
                ("second_", (T_C_UPPER, *CROSSING[1:])),
            ),
            _make_two_crossings,
        ),
        Family(
            "head_on",
            "along the path's tangent towards the robot, at p_c at t_c",
            True,
            (("", (T_C, ParamDecl("speed", "m/s", "speed", "its speed"))),),
            _along("head_on", -1.0, lambda values, s_c, t_c: values.get("speed")),
        ),
        Family(
            "slower_ahead",
            "ahead along the path, slower: the nominal plan catches it at t_c",
            True,
            (
                (
                    "",
                    (
                        T_C,
                        ParamDecl(
                            "speed_fraction",
                            "",
                            "speed_fraction",
                            "its speed over the robot's mean nominal s_c / t_c",
                        ),
                    ),
                ),
            ),
            _along(
                "ahead",
                1.0,
                lambda values, s_c, t_c: values.get("speed_fraction") * s_c / t_c,
            ),
        ),
        Family(
            "stationary",
            "at rest at p_c",
            True,
            (("", (T_C,)),),
            _along("stationary", 1.0, lambda values, s_c, t_c: 0.0),
        ),
        Family(
            "near_miss",
            "a crossing shifted in time: the nominal plan keeps its clearance",
            False,
            (("", CROSSING),),
            _make_near_miss,
            extra=(
                ParamDecl("time_offset", "s", "time_offset", "meeting time shift"),
                ParamDecl("offset_sign_t", "", SIGN, "its sign", sign=True),
            ),
        ),
    )
}


def family_of(fam) -> Family:
    """The registered `Family` of family config `fam` (ValueError if none)."""
    try:
        return REGISTRY[fam.family]
    except KeyError:
        raise ValueError(f"unknown family {fam.family!r}") from None


def parameters(fam) -> list[Parameter]:
    """The parameters of family config `fam` (`Family.parameters`)."""
    return family_of(fam).parameters(fam)


def meeting_on(offline) -> Callable:
    """meeting(fraction) -> (t_c [s], s_c [m], p_c [m], theta_c [rad]): the
    robot's nominal arc length, position and path heading at t_c =
    fraction x T on the nominal plan of `offline`."""
    path, nominal = offline.path, offline.nominal
    T = nominal.final_time

    def meeting(fraction):
        t_c = fraction * T
        s_c = float(nominal.s_n(t_c))
        return t_c, s_c, path.position(s_c)[:2], float(path.heading(s_c))

    return meeting


def make_obstacles(fam, offline, values) -> list[ObstacleConfig]:
    """The obstacles of family config `fam` on the nominal plan of `offline`,
    their parameters from `values` (`DrawnValues` or `VectorValues`)."""
    placed = family_of(fam).make(fam, values, meeting_on(offline))
    values.finish(placed)
    return [o for o, _, _ in placed]


def random_footprint(rng: np.random.Generator, fam) -> list[list[float]]:
    """Vertices [m] (counter-clockwise, centred) of a random box or convex polygon."""
    shape = fam.shape
    if shape == "mixed":
        shape = "box" if rng.uniform() < 0.5 else "polygon"
    if shape == "box":
        a, b = rng.uniform(*fam.size, size=2) / 2.0
        return [[-a, -b], [a, -b], [a, b], [-a, b]]
    n = int(rng.integers(fam.polygon_vertices[0], fam.polygon_vertices[1] + 1))
    a, b = rng.uniform(*fam.size, size=2) / 2.0
    # Points on an ellipse are in convex position; a minimum angular gap keeps
    # the polygon from having near-duplicate vertices.
    for _ in range(MAX_POLYGON_DRAWS):
        angles = np.sort(rng.uniform(0.0, 2.0 * np.pi, size=n))
        gaps = np.diff(np.append(angles, angles[0] + 2.0 * np.pi))
        if gaps.min() > 0.2 * (2.0 * np.pi / n):
            break
    else:
        raise ValueError(
            f"no {n}-vertex polygon with well-spread vertices in "
            f"{MAX_POLYGON_DRAWS} draws (use fewer polygon_vertices)"
        )
    vertices = np.column_stack([a * np.cos(angles), b * np.sin(angles)])
    vertices -= ConvexPolygon.from_vertices(vertices).centroid
    return vertices.tolist()


def _box(a: float, b: float) -> list[list[float]]:
    return [[-a / 2, -b / 2], [a / 2, -b / 2], [a / 2, b / 2], [-a / 2, b / 2]]


def polygon_footprint(n: int, a: float, b: float, rotation_deg: float, gaps):
    """Vertices [m] (counter-clockwise, centred on the centroid) of the convex
    polygon of `n` points on the ellipse of axes a, b [m] at the angles
    rotation + the cumulated gaps: gap i is 0.2 (2 pi / n) (the smallest
    gap `families.random_footprint` accepts) plus the share (0.05 +
    gaps[i]) / sum of the rest of the circle, so every polygon the search
    proposes is one the generator can draw."""
    g0 = 0.2 * 2.0 * math.pi / n
    w = 0.05 + np.asarray(gaps[:n], dtype=float)
    steps = g0 + (2.0 * math.pi - n * g0) * w / w.sum()
    angles = math.radians(rotation_deg) + np.concatenate([[0.0], np.cumsum(steps[:-1])])
    vertices = np.column_stack([a / 2 * np.cos(angles), b / 2 * np.sin(angles)])
    vertices -= ConvexPolygon.from_vertices(vertices).centroid
    return vertices.tolist()


class DrawnValues:
    """Generation's parameter values: each drawn from `rng` when asked for
    (uniform in its declared range; a sign -1 or +1 with equal
    probability); the footprint by `random_footprint`; the offsets last,
    after all obstacles (so a spec without `offset` draws what it drew
    before `offset` existed), added to the finished obstacles."""

    trig = NUMPY_TRIG

    def __init__(self, rng: np.random.Generator, fam):
        self.rng, self.fam = rng, fam
        self.declared = {q.name: q for q in parameters(fam)}

    def get(self, name: str) -> float:
        """A uniform draw in the range of parameter `name` [its unit]."""
        q = self.declared[name]
        return self.rng.uniform(q.lo, q.hi)

    def sign(self, name: str) -> float:
        """-1 or +1, equally likely (the side parameter `name`)."""
        return self.rng.choice([-1.0, 1.0])

    def footprint(self, prefix: str) -> list[list[float]]:
        """A random footprint's vertices [m] (`random_footprint`)."""
        return random_footprint(self.rng, self.fam)

    def place(self, p_c, theta: float, prefix: str):
        """The meeting point as is [m]: generation offsets in `finish`."""
        return p_c

    def finish(self, placed) -> None:
        """With a declared `offset`, move each placed obstacle off the path."""
        if self.fam.offset[1] > 0:
            for o, theta, prefix in placed:
                delta = self.get(f"{prefix}offset") * self.sign(f"{prefix}offset_sign")
                normal = self.trig.normal(theta)
                o.position = (np.asarray(o.position) + delta * normal).tolist()


class VectorValues:
    """The search's parameter values: read from the vector `x`, laid out as
    `parameters(fam)`; a sign parameter is +1 where >= 0; the footprint from
    its parameters (`polygon_footprint`); the offset added to the meeting
    point."""

    trig = MATH_TRIG

    def __init__(self, fam, x):
        self.fam = fam
        self.p = {q.name: float(v) for q, v in zip(parameters(fam), x)}

    def get(self, name: str) -> float:
        """The value of parameter `name` [its unit]."""
        return self.p[name]

    def sign(self, name: str) -> float:
        """+1 or -1: the sign of parameter `name` (0 counts as +1)."""
        return 1.0 if self.p[name] >= 0 else -1.0

    def footprint(self, prefix: str) -> list[list[float]]:
        """The footprint's vertices [m] from its parameters."""
        fam, p = self.fam, self.p
        a, b = p[f"{prefix}side_x"], p[f"{prefix}side_y"]
        polygon = fam.shape == "polygon" or (
            fam.shape == "mixed" and p[f"{prefix}polygon"] >= 0
        )
        if not polygon:
            return _box(a, b)
        n = int(round(p[f"{prefix}vertices"]))
        gaps = [p[f"{prefix}gap_{i}"] for i in range(int(fam.polygon_vertices[1]))]
        return polygon_footprint(n, a, b, p[f"{prefix}rotation_deg"], gaps)

    def place(self, p_c, theta: float, prefix: str):
        """The meeting point moved off the path by the offset [m], if declared."""
        return p_c + self._offset(prefix, theta)

    def _offset(self, prefix: str, theta: float) -> np.ndarray:
        """The displacement [m] of an obstacle's motion off the path (see
        `families` `offset`), zero unless the family declares one."""
        if self.fam.offset[1] <= 0:
            return np.zeros(2)
        sign = self.sign(f"{prefix}offset_sign")
        normal = np.array([-math.sin(theta), math.cos(theta)])
        return sign * self.get(f"{prefix}offset") * normal

    def finish(self, placed) -> None:
        """Nothing: the offsets are in the meeting points (`place`)."""
