"""Analytic path profiles and the toppra oracle, shared by tests and benchmarks.

The profiles need no `Path`: the case-study robot (spec section 4: m = 60 kg,
I_zz = 32 kg m^2, U1 = 140 N, U2 = 60 N, V_max = 8 m/s, eta = 0.12) on a 14.6 m
path with an analytic curvature f(s), M = m + I f^2, a = I f f', the
point-mass skid bound min(V_max, sqrt(eta g / |f|)). Kinds: "straight", "arc"
(one smooth bump), "s_curve" (left then right), "s_curve_hill" (the S-curve
with a grade z' = 0.08 sin(pi s / L)).

`toppra_duration` needs the test-only dependency `toppra` (imported on use).
"""

import numpy as np

from pfs_drake.offline.band import PathProfile

MASS, INERTIA, ETA, G = 60.0, 32.0, 0.12, 9.81  # kg, kg m^2, -, m/s^2
U1, U2, V_MAX, LENGTH = 140.0, 60.0, 8.0, 14.6  # N, N, m/s, m
KAPPA = 0.5  # peak curvature [1/m]; v_skid dips to sqrt(eta g / KAPPA) ~ 1.53 m/s
N_GRID = 1000


def curvature(kind, s):
    """Curvature f [1/m] and f' [1/m^2] of the test paths at s [m]."""
    s = np.asarray(s, dtype=float)
    w = np.pi / LENGTH
    if kind == "straight":
        return np.zeros_like(s), np.zeros_like(s)
    if kind == "arc":  # one smooth bump, zero at both ends
        return KAPPA * np.sin(w * s) ** 2, KAPPA * w * np.sin(2.0 * w * s)
    if kind in ("s_curve", "s_curve_hill"):  # left then right, sign change mid-way
        return KAPPA * np.sin(2.0 * w * s), 2.0 * KAPPA * w * np.cos(2.0 * w * s)
    raise ValueError(kind)


def gravity_force(kind, s, grade=0.0):
    """m g z'(s) [N]: `grade`, plus z' = 0.08 sin(pi s / L) for `s_curve_hill`."""
    s = np.asarray(s, dtype=float)
    z_prime = np.full_like(s, grade)
    if kind == "s_curve_hill":
        z_prime = z_prime + 0.08 * np.sin(np.pi * s / LENGTH)
    return MASS * G * z_prime


def skid_bound(kind, s):
    """Point-mass skid bound min(V_max, sqrt(eta g / |f|)) [m/s] at s [m]."""
    f, _ = curvature(kind, s)
    with np.errstate(divide="ignore", over="ignore"):  # f = 0: only V_max limits
        return np.minimum(V_MAX, np.sqrt(ETA * G / np.abs(f)))


def coefficients(kind, s):
    """(M [kg], a [kg/m], m g z' [N]) of the continuous model."""
    f, fp = curvature(kind, s)
    return MASS + INERTIA * f**2, INERTIA * f * fp, gravity_force(kind, s)


def make_profile(kind, n=N_GRID, v_0=0.0, v_f=0.0, v_skid=None, gz=None) -> PathProfile:
    """`kind` sampled on an n-point grid; v_skid [m/s] and gz [N] may be overridden."""
    s = np.linspace(0.0, LENGTH, n)
    M, a, gravity = coefficients(kind, s)
    return PathProfile(
        s=s,
        M=M,
        a=a,
        gravity_force=gravity if gz is None else gz,
        v_skid=skid_bound(kind, s) if v_skid is None else v_skid,
        U1=U1,
        U2=U2,
        v_0=v_0,
        v_f=v_f,
    )


def toppra_duration(kind, gridpoints) -> float:
    """Minimum time [s] by toppra: 1-dof path q(s) = s, torque = path force."""
    try:
        import toppra
        import toppra.algorithm
        import toppra.constraint
    except ImportError as e:
        raise ImportError(
            "toppra_duration needs the test extra: pip install -e '.[test]'"
        ) from e

    path = toppra.SplineInterpolator([0.0, LENGTH], [[0.0], [LENGTH]])

    def inv_dyn(q, qd, qdd):
        M, a, gz = coefficients(kind, q)
        return M * qdd + a * qd**2 + gz

    def velocity_limit(q):
        v = float(skid_bound(kind, np.atleast_1d(q))[0])
        return np.array([[-v, v]])

    constraints = [
        toppra.constraint.JointTorqueConstraint(
            inv_dyn,
            [[-U2, U1]],
            [0.0],
            discretization_scheme=toppra.constraint.DiscretizationType.Interpolation,
        ),
        toppra.constraint.JointVelocityConstraintVarying(velocity_limit),
    ]
    instance = toppra.algorithm.TOPPRA(
        constraints, path, gridpoints=gridpoints, parametrizer="ParametrizeConstAccel"
    )
    instance.compute_parameterization(0.0, 0.0)
    sd = instance.problem_data.sd_vec
    if sd is None:
        raise RuntimeError(f"toppra failed: {instance.problem_data.return_code}")
    # toppra's own constant-acceleration time between gridpoints, as ours.
    return float(np.sum(2.0 * np.diff(gridpoints) / (sd[:-1] + sd[1:])))
