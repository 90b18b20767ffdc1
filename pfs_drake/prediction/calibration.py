"""The predicted obstacle set of the s-t planner: the motion model's
predicted poses (with constant velocity, the default, or with the
estimator's model: `st_planner.prediction`) and the inflation around them
(`st_planner.occupancy`, docs/prediction.md), and the coverage of such sets.

* "inflated" (the default, unchanged): min(k_sigma sigma(t), inflation_max),
  sigma(t) the worst-axis standard deviation of the predicted position
  (`occupancy.predict_poses`), plus a_max t^2 / 2 with a_max
  `st_planner.acceleration_bound` (0 by default): the displacement an
  acceleration of at most a_max adds to the extrapolation.
* "calibrated": a radius per horizon step h (the planner's knots t_h = h
  dt_plan) calibrated on-line by adaptive conformal inference (ACI, Gibbs
  and Candes 2021). Every replan stores each obstacle's predicted centres
  at the knots; when a knot's time comes, the residual e = |p_now -
  p_predicted| (p_now the estimate's position then: the planner sees no
  ground truth) is a score of step h. Per step, with the target miscoverage
  alpha (`occupancy_alpha`, 0.05) and step gamma = `ACI_GAMMA`:
      err = 1 if e > r_h else 0   (r_h the radius the set used)
      alpha_h <- alpha_h + gamma (alpha - err)
      q_h = the ceil((n + 1)(1 - alpha_h)) / n empirical quantile of the
            step's last `ACI_WINDOW` scores (the largest when that level
            is above 1, i.e. alpha_h <= 1 / (n + 1)),
      r_h = q_h + k_sigma sigma_0, sigma_0 the worst-axis standard
            deviation of the estimate's position now: the scores miss the
            estimator's own error, |p - c| <= |p_hat - c| + |p - p_hat|.
  ACI's guarantee: the long-run fraction of errors tends to alpha whatever
  the scores' distribution (|mean err - alpha| <= (max(alpha_1, 1 - alpha_1)
  + gamma) / (gamma T) over T scores). Before a step has `ACI_MIN_SCORES`
  scores (the first t_h seconds of a track, at least) the radius is the
  covariance-and-bounded-acceleration one:
      r(t) = k_sigma sigma(t) + a_max t^2 / 2   (a_max `occupancy_acceleration`),
  the displacement an acceleration of at most a_max adds to the model's
  extrapolation, plus its k_sigma spread.

Two declared options change the scores and the warm-up (beyond the above,
which stays the default):

* `occupancy_scores: measurement`: the score of step h is the distance
  from the predicted centre to the obstacle's *measurement* stamped at the
  knot's time, not to the estimate then (`measure` hands the measurements
  in before each `observe`). The estimate is a poor stand-in for the truth
  on real traffic: a filter whose innovation gate rejects a manoeuvring car
  coasts on its own prediction, so the score against it is exactly 0
  while the car is metres away, and an accepted update moves the estimate
  only a gain's fraction of the way to the measurement (measured on the
  recorded scenes: docs/prediction.md). A measurement is the truth plus
  the sensor's noise, independent of the prediction error: the quantile of
  |z - c| is then at least that of |p - c| (a sum of independent
  symmetric unimodal errors is less peaked than either, Birnbaum 1948;
  Sherman 1955 in the plane), so no estimator term is added: r_h = q_h.
  Steps are scored only when a valid measurement is stamped within
  dt_plan / 4 of the knot, once per measurement.
* `occupancy_warmup: pooled`: a step without its own `ACI_MIN_SCORES`
  scores takes the largest of the bounded-acceleration radius and the
  calibrated radii of the shorter steps (their scores pooled as a floor:
  a prediction error at a longer horizon is not expected to be smaller).
  The first steps fill within a second, the far ones need h dt_plan
  seconds and 20 scores, which a short recording may never give.
* `occupancy_warmup: scaled`: the pooled floor, and two more lower bounds
  (the radius is the largest of them all):
  - a step with 1 <= n < `ACI_MIN_SCORES` scores takes their largest: for
    exchangeable scores a new one exceeds the largest of n with
    probability 1 / (n + 1) (the conformal set at the highest level n
    scores allow; the 95 % one needs n >= 19);
  - a step beyond the longest calibrated one h0 takes r_h0 t_h / t_h0,
    and beyond the longest step with a score its largest grown alike: an
    error that grows at most linearly over the horizon (e(t) = a + b t,
    a, b >= 0: an estimate's offset and a velocity error) has e(t) / t
    non-increasing, so r_h0 t / t_h0 covers at t whatever e(t_h0) <= r_h0
    covers. Measured on the recorded scenes (docs/prediction.md): the
    far steps of a 3-10 s recording rarely calibrate, and the pooled floor
    (the shorter steps' radii) covered 32 % at 4 s on USA_Peach-4_8. The
    spread ratio sigma(t_h) / sigma(t_h0) instead of t_h / t_h0 was
    measured too: the same coverage with constant velocity, but 94-97 m
    median radii at 4 s with the accelerating and turning models (their
    acceleration and yaw-rate spreads grow faster than the errors do)
    against 69 m.

`occupancy_prior` (declared, empty by default): radii per horizon step
learned on other recordings (`conformal_prior` of their prediction
errors, the conformal 1 - alpha quantile per step), the least radius of a
step while it has fewer than `ACI_MIN_SCORES` scores of its own, whatever
the warm-up: the prior is calibration carried across recordings, so the
first predictions of a recording and the far steps of a short one are
calibrated too, and a step's own scores replace it once it has enough.
Beyond the prior's last step it grows in proportion to the horizon (the
linear-growth argument of `scaled`). Measured leave-one-scene-out on the
recorded scenes (docs/prediction.md).

`occupancy_envelope` (declared, off by default): every radius is at least
each shorter calibrated step's grown in proportion to the horizon,
t_h max over h' < h of r_h' / t_h' (the `scaled` warm-up's linear-growth
bound taken from every calibrated step, not only beyond the longest).
A residual of step h is known only t_h after its prediction: the scores
of step h at time t are of predictions made by t - t_h, a shorter step
h' has them up to t - t_h'. Where the errors change within a recording
(a young track's acceleration estimate), the shorter steps see it first,
and their radii grown to t_h carry it to step h before its own scores do.
Measured on the recorded scenes leave-one-scene-out (docs/prediction.md).

`occupancy_floor` (declared, off by default): every calibrated radius is
at least k_sigma sigma(t), the model's propagated spread of this
prediction (a young or coasting track's covariance is wider than the
pooled scores say).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from pfs_drake.prediction.covering import covering_radius, covering_radius_stack
from pfs_drake.prediction.occupancy import predict_poses

# ACI's step on alpha_h [-] (Gibbs and Candes 2021 use 0.005 to 0.05);
# 0.005 moves the quantile level by at most 0.5 % per score.
ACI_GAMMA = 0.005
# Scores kept per horizon step: ~10 s of a few obstacles at 10 replans/s.
ACI_WINDOW = 400
# Scores a step needs before its calibrated radius replaces the
# bounded-acceleration one: the 1 - alpha = 95 % quantile of fewer than 20
# scores is their maximum.
ACI_MIN_SCORES = 20
# The score sources and warm-ups (module docstring; st_planner.occupancy_scores
# and st_planner.occupancy_warmup).
SCORE_SOURCES = ("estimate", "measurement")
WARMUPS = ("bound", "pooled", "scaled")


class ConformalRadius:
    """ACI radii per horizon step (module docstring), pooled over obstacles.

    Args:
        num_steps: the horizon steps h = 0 .. num_steps - 1.
        alpha: the miscoverage target in (0, 1).
    """

    def __init__(self, num_steps: int, alpha: float):
        if not (0.0 < alpha < 1.0):
            raise ValueError(f"alpha must be in (0, 1), got {alpha}")
        self.alpha = float(alpha)
        self.alpha_h = np.full(int(num_steps), self.alpha)
        self.scores = [deque(maxlen=ACI_WINDOW) for _ in range(int(num_steps))]
        self.radii = np.full(int(num_steps), np.nan)  # nan: not calibrated yet
        # The largest score of each step (nan: none yet), the conformal
        # radius at level n / (n + 1) while n < ACI_MIN_SCORES.
        self.largest = np.full(int(num_steps), np.nan)

    @staticmethod
    def quantile(scores, alpha: float) -> float:
        """The ceil((n + 1)(1 - alpha)) / n empirical quantile of `scores`
        (the largest when that level is above 1, 0 below 0)."""
        n = len(scores)
        level = math.ceil((n + 1) * (1.0 - alpha)) / n
        ordered = np.sort(np.fromiter(scores, float))
        if level >= 1.0:
            return float(ordered[-1])
        if level <= 0.0:
            return 0.0
        return float(ordered[max(math.ceil(level * n) - 1, 0)])

    def update(
        self, h: int, score: float, used_radius: float, adapt: bool = True
    ) -> None:
        """One residual `score` [m] of step h, whose set had `used_radius` [m];
        `adapt` False keeps alpha_h (the radius was not this step's ACI one)."""
        if adapt:
            err = 1.0 if score > used_radius else 0.0
            self.alpha_h[h] += ACI_GAMMA * (self.alpha - err)
        self.scores[h].append(float(score))
        self.largest[h] = np.fmax(self.largest[h], float(score))
        if len(self.scores[h]) >= ACI_MIN_SCORES:
            self.radii[h] = self.quantile(self.scores[h], self.alpha_h[h])


class OccupancyPredictor:
    """The planner's predicted set of each obstacle (module docstring).

    Args:
        params: the `StPlannerParams` (model, occupancy, k_sigma,
            inflation_max, occupancy_alpha, occupancy_acceleration,
            occupancy_scores, occupancy_warmup, dt_plan, horizon).
    """

    def __init__(self, params):
        # The choices are checked once, where `StPlannerParams` is built.
        self.model = params.planner_model
        self.mode = params.occupancy
        self.scores_from = params.occupancy_scores
        self.warmup = params.occupancy_warmup
        self.floor = bool(params.occupancy_floor)
        self.envelope = bool(params.occupancy_envelope)
        # measurement scores: the measurements handed in since the last
        # observe, (obstacle, x [m], y [m], stamp [s]), and the last stamp
        # taken per obstacle (each measurement is scored once).
        self._measured: list = []
        self._last_stamp: dict = {}
        # st_planner.acceleration_bound: a_max t^2 / 2 added to the inflated
        # radius (0: as before; the calibrated one has its own bound).
        self.a_bound = float(params.acceleration_bound)
        # st_planner.velocity_cover: the cap on the position term only
        # (`pfs_drake.prediction.covering`).
        self.velocity_cover = bool(params.velocity_cover)
        # st_planner.obstacle_speed_max [m/s]: the covering radius's speed
        # bound (0: none).
        self.speed_max = float(params.obstacle_speed_max)
        # st_planner.unmeasured_velocity: confirm leaves a track whose
        # velocity sigma is still the estimator's prior to its position term.
        self.unmeasured = (
            float(params.velocity_prior)
            if params.unmeasured_velocity == "confirm"
            else np.inf
        )
        # The estimator's update count per obstacle (`set_updates`; None:
        # unknown, the sigma rule above tells an unmeasured track).
        self._updates = None
        self.k_sigma = float(params.k_sigma)
        self.inflation_max = float(params.inflation_max)
        self.a_max = float(params.occupancy_acceleration)
        self.dt = float(params.dt_plan)
        self.knots = np.arange(params.num_intervals + 1) * self.dt
        self.calibration = ConformalRadius(len(self.knots), params.occupancy_alpha)
        self.prior = prior_at_knots(params.occupancy_prior, self.knots)
        # (made at [s], {obstacle: (centres (n_h, 2), radii (n_h,), whether
        # each step's radius was calibrated (n_h,))}).
        self._made = deque(maxlen=len(self.knots) + 1)
        self._last_t = -math.inf

    def set_updates(self, updates) -> None:
        """Hands in the obstacles' update counts (`EstimatorStatus.updates`:
        measurements used since the track's birth or re-initialization; a
        sequence, None per unknown obstacle, or None for all). With
        `unmeasured_velocity: confirm` a track with a count is unmeasured
        exactly when the count is 0 (a track that coasted until its sigma
        grew back to the prior is measured); without one, the sigma rule."""
        self._updates = None if updates is None else list(updates)

    def _unconfirmed(self, rows):
        """Per row of `rows` (obstacle indices) True / False from its update
        count, or None (the sigma rule) when no counts are known."""
        if self._updates is None or rows is None or not np.isfinite(self.unmeasured):
            return None
        counts = [self._updates[j] for j in rows]
        if any(c is None for c in counts):
            return None
        return np.asarray(counts, dtype=float) < 1

    def measure(self, measurements) -> None:
        """Hands in the obstacles' current measurements (`occupancy_scores:
        measurement`; ignored otherwise): per obstacle None or (x [m], y
        [m], stamp [s]) of a valid one. Call it at every sensor sample (or
        more often: a stamp already handed in is skipped); the next
        `observe` scores the predictions whose knot is at their stamps."""
        if self.mode != "calibrated" or self.scores_from != "measurement":
            return
        for j, z in enumerate(measurements):
            if z is not None and float(z[2]) > self._last_stamp.get(j, -math.inf):
                self._last_stamp[j] = float(z[2])
                self._measured.append((j, float(z[0]), float(z[1]), float(z[2])))

    def _knot(self, made_at: float, at: float):
        """The step h whose knot made_at + h dt_plan is within dt_plan / 4
        of `at` [s], or None."""
        h = round((at - made_at) / self.dt)
        if 0 < h < len(self.knots) and abs(at - made_at - h * self.dt) <= (
            0.25 * self.dt
        ):
            return h
        return None

    def _score(self, h: int, point, stored) -> None:
        centres, radii, calibrated = stored
        score = math.hypot(point[0] - centres[h, 0], point[1] - centres[h, 1])
        # With the pooled warm-up ACI adapts only on radii it set: the hits
        # of a wide warm-up radius would otherwise lower the step's
        # quantile level before it has one (measured: 98.7 -> 94.7 % at 1 s
        # on the recorded scenes).
        adapt = self.warmup == "bound" or bool(calibrated[h])
        self.calibration.update(h, score, radii[h], adapt)

    def observe(self, t: float, estimates, covariances) -> None:
        """At a replan at t [s] with the obstacles' estimates and
        covariances (None for an unknown obstacle): score the past
        predictions whose knot time is now against the estimates'
        positions (measurement scores: those whose knot is at the stamp of
        a measurement handed to `measure` since the last call, against
        it), then store this replan's (calibrated mode only; the inflated
        set learns nothing)."""
        if self.mode != "calibrated" or not t > self._last_t:
            return
        self._last_t = t
        if self.scores_from == "estimate":
            points = [
                (j, est[0], est[1], t)
                for j, est in enumerate(estimates)
                if est is not None
            ]
        else:
            points, self._measured = self._measured, []
        for made_at, predictions in self._made:
            for j, x, y, at in points:
                h = self._knot(made_at, at)
                if h is not None and j in predictions:
                    self._score(h, (x, y), predictions[j])
        stored = {}
        for j, (est, cov) in enumerate(zip(estimates, covariances)):
            if est is not None:
                stored[j] = (
                    predict_poses(est, np.zeros(64), self.knots, self.model)[0][:, :2],
                    self.radii(est, cov, self.knots),
                    np.isfinite(self.calibration.radii),
                )
        self._made.append((t, stored))

    def _sigma(self, estimate, covariance, t) -> np.ndarray:
        if covariance is None:
            return np.zeros_like(t)
        return predict_poses(estimate, covariance, t, self.model)[1]

    def _warm(self, sigma, t) -> np.ndarray:
        """The bounded-acceleration radius k_sigma sigma(t) + a_max t^2 / 2."""
        return self.k_sigma * sigma + 0.5 * self.a_max * t * t

    def _scaled(self) -> np.ndarray:
        """The `scaled` warm-up's own bounds per knot [m]: the largest
        score of a step with fewer than ACI_MIN_SCORES, and beyond a step
        h0 its radius times t_h / t_h0, for h0 both the longest calibrated
        step and the longest step with a score (its largest); nan where
        none applies."""
        cal = self.calibration
        few = np.where(np.isfinite(cal.radii), np.nan, cal.largest)
        out = few.copy()
        steps = np.arange(len(self.knots))
        for radii in (cal.radii, np.fmax(cal.radii, few)):
            done = np.nonzero(np.isfinite(radii))[0]
            if len(done):
                h0 = int(done[-1])
                grown = radii[h0] * self.knots / self.knots[h0]
                out = np.where(steps > h0, np.fmax(out, grown), out)
        return out

    def _envelope(self) -> np.ndarray:
        """`occupancy_envelope`'s bound per knot [m]: t_h max over the
        calibrated steps 0 < h' < h of r_h' / t_h' (nan where none)."""
        ratio = np.full(len(self.knots), np.nan)
        ratio[1:] = self.calibration.radii[1:] / self.knots[1:]
        # The best ratio over the steps strictly shorter than h.
        shorter = np.full(len(self.knots), np.nan)
        shorter[1:] = np.fmax.accumulate(ratio)[:-1]
        return shorter * self.knots

    def radii(self, estimate, covariance, times) -> np.ndarray:
        """The calibrated radius at `times` [s] (n_t,) [m]: the ACI radius
        of the nearest knot plus k_sigma sigma_0 (measurement scores: the
        ACI radius alone), or before it is calibrated the bounded-
        acceleration radius k_sigma sigma(t) + a_max t^2 / 2 (`pooled`
        warm-up: at least the calibrated radii of the shorter steps;
        `scaled`: also at least `_scaled`'s bounds; with `occupancy_prior`
        at least the prior's radius); `occupancy_envelope`: every radius at
        least `_envelope`'s bound; `occupancy_floor`:
        every radius at least k_sigma sigma(t)."""
        t = np.asarray(times, float)
        sigma = self._sigma(estimate, covariance, t)
        fallback = self._warm(sigma, t)
        h = np.clip(np.rint(t / self.dt).astype(int), 0, len(self.knots) - 1)
        if self.warmup in ("pooled", "scaled"):
            # The calibrated radii of the shorter steps as a floor (nan:
            # not calibrated, left out by fmax).
            floor = np.fmax.accumulate(self.calibration.radii)
            fallback = np.fmax(fallback, floor[h])
        if self.warmup == "scaled":
            fallback = np.fmax(fallback, self._scaled()[h])
        if self.prior is not None:
            fallback = np.fmax(fallback, self.prior[h])
        # The scores are residuals against later estimates, which carry the
        # estimator's own error: |p - c| <= |p_hat - c| + |p - p_hat|, and
        # the last term is covered by k_sigma of the estimate's position
        # spread (without it, coverage at 0.1 s was 88 %: measured).
        now = 0.0
        if covariance is not None and self.scores_from == "estimate":
            now = (
                self.k_sigma
                * predict_poses(estimate, covariance, [0.0], self.model)[1][0]
            )
        calibrated = self.calibration.radii[h] + now
        out = np.where(np.isfinite(calibrated), calibrated, fallback)
        out = np.where(np.isfinite(out), out, fallback)
        if self.envelope:
            out = np.fmax(out, self._envelope()[h] + now)
        if self.floor:
            out = np.fmax(out, self.k_sigma * sigma)
        return out

    def predict(self, estimate, covariance, times, row=None):
        """(poses (n_t, 3) [x, y, yaw], inflation (n_t,) [m]) of one obstacle
        (`row`: its index, for its update count; None: the sigma rule)."""
        poses, sigma = predict_poses(estimate, covariance, times, self.model)
        if self.mode == "inflated":
            rows = None if row is None else [row]
            return poses, self.inflated_radius(
                sigma, times, covariance, estimate, rows=rows
            )
        return poses, self.radii(estimate, covariance, times)

    def inflated_radius(
        self, sigma, times, covariance, estimate=None, rows=None
    ) -> np.ndarray:
        """The inflated mode's radius [m] for the spread sigma (n_t,) [m] of
        one obstacle, or (k, n_t) of k stacked obstacles, at `times` (n_t,)
        [s], their estimates' covariance (8x8, or a list of k) and estimates
        (8-vector, or a list of k; needed with `obstacle_speed_max`): with
        `velocity_cover` the covering radius (`covering_radius`: the cap on
        the position term only; at most r_p + |c(t) - p| + V t with the
        speed bound V), else min(k_sigma sigma, inflation_max); plus
        a_bound t^2 / 2. Rows of stacked obstacles get the values of one
        obstacle's `predict`. `rows`: the obstacles' indices (their update
        counts, `set_updates`, tell `unmeasured_velocity: confirm` which
        tracks are unmeasured; None: their sigma)."""
        if self.velocity_cover:
            cover = covering_radius if np.ndim(sigma) == 1 else covering_radius_stack
            radius = cover(
                covariance,
                times,
                self.k_sigma,
                self.inflation_max,
                self.model == "constant_acceleration",
                estimate,
                self.speed_max,
                self.unmeasured,
                self._unconfirmed(rows),
            )
        else:
            radius = np.minimum(self.k_sigma * sigma, self.inflation_max)
        if self.a_bound > 0:
            t = np.asarray(times, float)
            radius = radius + 0.5 * self.a_bound * t * t
        return radius

    def bound(self, inflations) -> float:
        """The largest inflation of `inflations` (arrays, or None) [m]:
        inflation_max in the capped inflated mode. (The planner's broad phase
        no longer takes one bound for all obstacles: it culls each against
        its own inflation per knot, `_StOccupancy._block_gaps`.)"""
        if self.mode == "inflated" and self.a_bound == 0 and not self.velocity_cover:
            return self.inflation_max
        values = [float(np.max(x)) for x in inflations if x is not None and len(x)]
        return max(values, default=0.0)


def conformal_prior(errors, alpha: float) -> np.ndarray:
    """Prior radii per horizon step from other recordings' prediction
    errors (`occupancy_prior`).

    Args:
        errors: (n, n_h) |true position - predicted centre| [m] of n
            predictions at the steps h = 0 .. n_h - 1 (nan: no truth then).
        alpha: the miscoverage target in (0, 1).

    Returns:
        (n_h,) the split-conformal radius of each step, the ceil((n_h' + 1)
        (1 - alpha)) / n_h' quantile of its n_h' finite errors
        (`ConformalRadius.quantile`), nan for a step with fewer than
        `ACI_MIN_SCORES` of them (too few for a 1 - alpha quantile).
    """
    if not (0.0 < alpha < 1.0):
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    errors = np.asarray(errors, float)
    if errors.ndim != 2:
        raise ValueError(f"errors must be (n, n_h), got shape {errors.shape}")
    out = np.full(errors.shape[1], np.nan)
    for h in range(errors.shape[1]):
        e = errors[np.isfinite(errors[:, h]), h]
        if len(e) >= ACI_MIN_SCORES:
            out[h] = ConformalRadius.quantile(e, alpha)
    return out


def prior_at_knots(prior, knots) -> np.ndarray | None:
    """`occupancy_prior` (radii [m] of the steps h = 1, 2, ...) at the
    predictor's `knots` [s] (knots[h] = h dt_plan): step 0 gets 0 (the
    estimate's own position), steps beyond the prior's last, h0, its radius
    grown as r_h0 t_h / t_h0; None for an empty prior."""
    prior = np.asarray(prior, float).reshape(-1)
    if not len(prior):
        return None
    knots = np.asarray(knots, float)
    out = np.zeros(len(knots))
    n = min(len(prior), len(knots) - 1)
    out[1 : n + 1] = prior[:n]
    if n < len(knots) - 1:
        out[n + 1 :] = prior[n - 1] * knots[n + 1 :] / knots[n]
    return out


def coverage(centres, radii, truth) -> tuple[np.ndarray, np.ndarray]:
    """The coverage of predicted discs per horizon step.

    Args:
        centres: (n, n_h, 2) predicted positions [m] (n predictions, n_h steps).
        radii: (n, n_h) the set's radius around each [m] (inf: everything).
        truth: (n, n_h, 2) the true positions at those times [m]; rows with
            a non-finite value (the obstacle absent) are left out per step.

    Returns:
        (coverage (n_h,): the fraction of true positions within the radius,
        median error (n_h,) [m]); nan where a step has no prediction.
    """
    centres, radii, truth = (np.asarray(a, float) for a in (centres, radii, truth))
    if centres.shape != truth.shape or centres.shape[:2] != radii.shape:
        raise ValueError(
            f"centres {centres.shape}, radii {radii.shape} and truth "
            f"{truth.shape} must be (n, n_h, 2), (n, n_h), (n, n_h, 2)"
        )
    error = np.hypot(*(truth - centres).transpose(2, 0, 1))
    valid = np.isfinite(error) & ~np.isnan(radii)
    n = valid.sum(axis=0)
    with np.errstate(invalid="ignore"):
        inside = np.where(valid, error <= radii, False).sum(axis=0) / n
        median = np.array(
            [
                np.median(error[valid[:, h], h]) if n[h] else np.nan
                for h in range(len(n))
            ]
        )
    return inside, median


def track_predictions(
    times,
    estimates,
    covariances,
    initialized,
    truth_at,
    predictor,
    period,
    measurements=None,
):
    """Replays the planner's predictions over recorded tracks.

    At every `period` [s] (a multiple of the tracks' sample period) from the
    first sample, `predictor` (`OccupancyPredictor`) observes the known
    obstacles' estimates (as `StPlanner.plan` does) and predicts each at its
    knots; the truth is read at the predicted times.

    Args:
        times: (n,) sample times [s].
        estimates: (N, n, 8), covariances: (N, n, 8, 8): the tracks.
        initialized: (N, n) bool: the track exists at that sample.
        truth_at: callable (j, times (m,)) -> (m, 2) true positions [m],
            nan where obstacle j is absent.
        predictor: an `OccupancyPredictor` (its knots are the horizons).
        period: the replan period [s].
        measurements: (N, n, 5) the sensor's [x, y, yaw, valid, stamp] at
            the samples, handed to `predictor.measure` at every sample
            (valid ones only), or None.

    Returns:
        (centres (k, n_h, 2), radii (k, n_h), truth (k, n_h, 2), ages (k,)):
        one row per (replan, known obstacle present at the replan), for
        `coverage`; ages: the time since the track's birth [s] (a fresh
        track's velocity is still converging from its prior).
    """
    times = np.asarray(times, float)
    step = max(int(round(period / (times[1] - times[0]))), 1)
    knots = predictor.knots
    centres, radii, truth, ages = [], [], [], []
    born = np.full(len(estimates), np.nan)
    for i in range(len(times)):
        # Births at every sample (a replan may fall between them).
        born = np.where(
            initialized[:, i], np.where(np.isnan(born), times[i], born), np.nan
        )
        if measurements is not None:
            predictor.measure(
                [
                    (m[0], m[1], m[4])
                    if m[3] > 0.5 and np.all(np.isfinite(m))
                    else None
                    for m in measurements[:, i]
                ]
            )
        if i % step:
            continue
        t = times[i]
        known = [
            estimates[j, i] if initialized[j, i] else None
            for j in range(len(estimates))
        ]
        covs = [
            covariances[j, i] if initialized[j, i] else None
            for j in range(len(estimates))
        ]
        predictor.observe(t, known, covs)
        for j, (est, cov) in enumerate(zip(known, covs)):
            if est is None or not np.all(np.isfinite(truth_at(j, np.array([t])))):
                continue
            poses, inflation = predictor.predict(est, cov, knots)
            centres.append(poses[:, :2])
            radii.append(inflation)
            truth.append(truth_at(j, t + knots))
            ages.append(t - born[j])
    if not centres:
        n_h = len(knots)
        empty = np.zeros((0, n_h, 2)), np.zeros((0, n_h)), np.zeros((0, n_h, 2))
        return (*empty, np.zeros(0))
    return np.array(centres), np.array(radii), np.array(truth), np.array(ages)


__all__ = [
    "ConformalRadius",
    "OccupancyPredictor",
    "conformal_prior",
    "coverage",
    "prior_at_knots",
    "track_predictions",
]
