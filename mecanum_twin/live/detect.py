"""Leaving the envelope, detected (docs/live.md, "The detector"): the innovations of the twin kept in step
(measured minus predicted, per signal) tested for a change, with thresholds set from a false-alarm rate.

Each innovation is taken less its signal's nominal bias, ``z = e - bias_s``, and scaled by nominal levels:
from a :class:`Calibration` (:func:`calibrate`, measured on a nominal stream), or from per-sample noise levels
``sigma_s`` alone (``identify``'s estimate, :func:`mecanum_twin.logs.replay.noise_level`, or given: white
noise, no bias). The tests run on non-overlapping windows of ``window_s`` seconds (a signal not sampled in a
window sits that window out):

* a chi-square test of the window's normalised innovations: per signal, the scatter of its samples about
  their window mean in units of its nominal spread there, ``sum (z - mean z)^2 / within_s^2`` (``n_s - 1``
  degrees of freedom; ``within_s = sigma_s`` for white noise), plus the window mean's own
  square in units of its nominal spread, ``(mean_s - bias_s)^2 / sd_s^2`` (one), summed over the signals:
  ``T`` over ``d = sum n_s`` (:func:`window_statistic`); for white noise (noise levels alone, ``sd_s = sigma_s /
  sqrt(n_s)``) it is the plain ``sum z^2``, while a calibrated ``sd_s`` carries the time correlation of the
  window means (a restarted pose keeps its restart's noise for the segment). ``T`` is read as a scaled
  chi-square ``T / c ~ chi2(d / c)`` (mean ``d``, variance ``2 c d``: Satterthwaite's moment match), ``c`` the
  ratio of ``T``'s variance on nominal windows to ``2 d`` (1 from noise levels alone): the threshold is
  ``c chi2.isf(alpha, d / c)`` (:func:`scaled_chi2_threshold`). It sees a shift of the mean and a growth of the
  spread alike;
* a two-sided CUSUM per signal on the window means, one step per window: ``v = (mean_s - bias_s) / sd_s /
  sqrt(f_s)``, ``sd_s`` the standard deviation of a window mean on nominal data (``sigma_s / sqrt(n_s)`` from
  noise levels alone), ``f_s`` the variance inflation of consecutive window means (their long-run variance
  over their variance; 1 from noise levels alone); ``g+ = max(0, g+ + v - k)``, ``g- = max(0, g- - v - k)``,
  alarm when either exceeds ``h`` (restarted at 0 after its alarm), ``h`` from Siegmund's approximation of
  the average run length (:func:`siegmund_arl`, :func:`cusum_threshold`).

The false-alarm rate ``F`` per hour is shared: half to the chi-square test (``alpha = (F / 2) window_s /
3600`` per window, ``3600 / window_s`` windows an hour), half to the ``2 m`` one-sided CUSUMs of the m signals
(each an average run length of ``4 m / F`` hours, in windows). The innovations of a twin restarted every
segment are correlated in time (the pose restarts on a noisy sample and keeps its offset for the segment;
the velocity from noisy wheel speeds drifts): the calibration's ``within_s``, ``sd_s``, ``c`` and ``f_s`` carry
that correlation into the thresholds, and the measured false-alarm rate (docs/live.md) says how well.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import optimize, stats

WINDOW_S = 0.1              # s: the window of the innovation's means
FALSE_ALARMS_PER_HOUR = 1.0
DRIFT = 0.5                 # CUSUM reference k: half the shift (in window-mean sd) it is tuned to
PATTERN_FRACTION = 0.5      # a signal whose CUSUM is at this fraction of h joins a detection's pattern
DOMINANCE = 10.0            # a wheel's score this many times every other wheel's stands alone (guess_kind)
MISFIT = 0.8                # this share of the wheels' innovation off every rigid motion: a slip (guess_kind)
SIEGMUND_SHIFT = 1.166      # Siegmund's overshoot correction for Gaussian increments: b = h + 1.166
WHEELS = ("w1", "w2", "w3", "w4")
POSE = ("x", "y", "theta")


# ------------------------------------------------------------------ the thresholds
def chi2_threshold(alpha: float, dof: float) -> float:
    """The chi-square test's threshold: ``P(chi2_dof > threshold) = alpha`` (``scipy.stats.chi2.isf``)."""
    return float(stats.chi2.isf(alpha, dof))


def scaled_chi2_threshold(alpha: float, d: float, c: float = 1.0) -> float:
    """The threshold of a sum of squares ``T`` of ``d`` normalised samples read as ``T / c ~ chi2(d / c)``
    (module doc): ``c chi2.isf(alpha, d / c)``; ``c = 1`` is the plain chi-square of ``d`` degrees of freedom."""
    return c * chi2_threshold(alpha, d / c)


def siegmund_arl(h: float, k: float, mu: float = 0.0) -> float:
    """Siegmund's approximation of a one-sided CUSUM's average run length (in steps) with reference ``k`` and
    threshold ``h`` for unit-variance Gaussian increments of mean ``mu``: with ``d = mu - k``,
    ``b = h + 1.166``: ``ARL = (exp(-2 d b) + 2 d b - 1) / (2 d^2)`` (``b^2`` at ``d = 0``)."""
    d, b = mu - k, h + SIEGMUND_SHIFT
    if abs(d) < 1e-12:
        return b * b
    return (math.exp(-2.0 * d * b) + 2.0 * d * b - 1.0) / (2.0 * d * d)


def cusum_threshold(arl0: float, k: float) -> float:
    """The threshold ``h`` whose in-control run length (:func:`siegmund_arl` at ``mu = 0``) is ``arl0`` steps
    (``scipy.optimize.brentq``)."""
    if not arl0 > siegmund_arl(0.0, k):
        raise ValueError(f"average run length {arl0!r}; allowed: more than {siegmund_arl(0.0, k):.3g} steps")
    hi = 1.0
    while siegmund_arl(hi, k) < arl0:      # the ARL grows without bound in h: a bracket by doubling
        hi *= 2.0
    return float(optimize.brentq(lambda h: math.log(siegmund_arl(h, k)) - math.log(arl0), 0.0, hi, xtol=1e-12))


def budget(false_alarms_per_hour: float, window_s: float, m: int) -> tuple[float, float]:
    """The false-alarm budget (module doc): the chi-square test's probability per window and each one-sided
    CUSUM's in-control average run length in windows."""
    if not false_alarms_per_hour > 0:
        raise ValueError(f"false_alarms_per_hour {false_alarms_per_hour!r}; allowed: > 0")
    per_hour = 3600.0 / window_s                   # windows an hour
    alpha = 0.5 * false_alarms_per_hour / per_hour
    arl0 = per_hour * 2.0 * m / (0.5 * false_alarms_per_hour)    # 2 m one-sided CUSUMs share F / 2
    return alpha, arl0


# ------------------------------------------------------------------ what nominal innovations look like
@dataclass
class Calibration:
    """Nominal innovations, per signal: ``bias`` (m,) their mean, ``sigma`` (m,) their per-sample standard
    deviation, ``within`` (m,) a sample's about its window's mean (``sigma`` for white noise; less where the
    windows share an offset: a restarted pose's); of their window means: ``sd`` (m,) the standard deviation,
    ``inflation`` (m,) the variance of the mean of ``group`` consecutive window means times ``group``, over
    ``sd^2`` (1: uncorrelated in time);
    ``chi2_scale`` the variance of the window's chi-square ``T`` over its white-noise value ``2 d`` (the module
    doc's ``c``); ``windows``: how many windows it was measured on; ``samples`` (m,): samples per window
    (median). ``inflation`` and ``chi2_scale`` are taken at least 1 (:func:`calibrate`); ``measured_inflation``
    and ``measured_chi2_scale`` are the estimates before."""

    signals: tuple[str, ...]
    bias: np.ndarray
    sigma: np.ndarray
    within: np.ndarray
    sd: np.ndarray
    inflation: np.ndarray
    chi2_scale: float
    windows: int
    samples: np.ndarray
    group: int = 1
    measured_inflation: np.ndarray | None = None
    measured_chi2_scale: float | None = None

    def as_dict(self) -> dict:
        return {"signals": list(self.signals), "bias": self.bias.tolist(), "sigma": self.sigma.tolist(),
                "within": self.within.tolist(), "sd": self.sd.tolist(), "inflation": self.inflation.tolist(),
                "chi2_scale": self.chi2_scale,
                "measured_inflation": None if self.measured_inflation is None else self.measured_inflation.tolist(),
                "measured_chi2_scale": self.measured_chi2_scale,
                "windows": self.windows, "samples": self.samples.tolist(), "group": self.group}


def window_index(t, window_s: float, t0: float | None = None) -> np.ndarray:
    """Each time's window ``j`` of ``[t0 + j window_s, t0 + (j + 1) window_s)`` (``t0``: the first time), (N,)."""
    t = np.asarray(t, float)
    t0 = float(t[0]) if t0 is None else float(t0)
    return np.floor((t - t0) / window_s + 1e-9).astype(np.int64)


def window_sums(j, values) -> tuple[np.ndarray, np.ndarray]:
    """Per window (``j`` from :func:`window_index`): the sum of each column's finite values (J, m) and their
    count (J, m)."""
    v = np.asarray(values, float)
    J = int(j[-1]) + 1
    ok = np.isfinite(v)
    n = np.zeros((J, v.shape[1]))
    s = np.zeros((J, v.shape[1]))
    np.add.at(n, j, ok)
    np.add.at(s, j, np.where(ok, v, 0.0))
    return s, n


def window_means(t, innovations, window_s: float, t0: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Per window (:func:`window_index`): the mean innovation of each signal (J, m) over its finite samples (NaN
    where none) and their counts (J, m)."""
    s, n = window_sums(window_index(t, window_s, t0), innovations)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, s / n, np.nan), n


def window_statistic(S, Q, n, sigma, sd=None) -> np.ndarray:
    """The chi-square terms of windows, per signal (module doc): from the window sums ``S`` of the bias-free
    innovations, ``Q`` of their squares and the counts ``n`` (..., m), the spread ``sigma`` (m,) of a sample
    about its window's mean and the window mean's nominal ``sd`` (m,; None: white, ``sigma / sqrt(n)``):
    ``(Q - S^2 / n) / sigma^2 + (S / n)^2 / sd^2``, 0 where ``n`` is 0. Summed over the signals it is the
    window's ``T``."""
    S, Q, n = (np.asarray(a, float) for a in (S, Q, n))
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(n > 0, S / n, 0.0)
        scatter = np.maximum(Q - S * mean, 0.0) / sigma**2
        own = mean**2 / (sigma**2 / np.where(n > 0, n, 1.0) if sd is None else np.asarray(sd, float) ** 2)
    return np.where(n > 0, scatter + own, 0.0)


def calibrate(signals, t, innovations, window_s: float = WINDOW_S, group_s: float = 1.0) -> Calibration:
    """A :class:`Calibration` from a nominal stream's innovations (``t`` (N,), ``innovations`` (N, m), NaN where
    not sampled), on the windows where every signal was sampled. The inflation is measured with groups of
    ``group_s`` seconds of windows (default one segment of the tracker: its restarts bound the correlation).

    The rule for the two ratios of variances, the inflation ``f_s`` (from ``G`` groups: relative standard error
    about ``sqrt(2 / (G - 1))``, so a 5 s calibration's five groups give values as low as 0.1 by chance) and the
    chi-square scale ``c`` (from the windows): each is floored at 1, its value for uncorrelated innovations,
    rather than shrunk toward 1. Below 1 neither describes the innovations of a twin restarted every segment:
    ``c < 1`` is impossible for Gaussian innovations (``Var T = 2 sum lambda_i^2 >= 2 d`` for a sum of squares of
    ``d`` correlated unit normals, eigenvalues ``lambda_i`` summing to ``d``), and ``f_s < 1`` would need window
    means anticorrelated, while a restart's offset, kept for the segment, correlates them positively. A value
    below 1 is the estimate's noise, and it errs the costly way: it lowers the thresholds and raises the
    false-alarm rate, where a value over the truth only slows the detection. The estimates before the floor
    are kept (``measured_inflation``, ``measured_chi2_scale``)."""
    e = np.asarray(innovations, float)
    j = window_index(t, window_s)
    bias = np.nanmean(e, 0)
    sigma = np.nanstd(e, 0, ddof=1)
    if not (sigma > 0).all():
        raise ValueError("calibrate: a signal's innovation does not vary; allowed: a nominal stream with noise")
    z = e - bias
    S, n = window_sums(j, z)
    Q, _ = window_sums(j, z * z)
    full = (n > 0).all(1)
    if full.sum() < 10:
        raise ValueError(f"calibrate: {int(full.sum())} windows with every signal sampled; allowed: at least 10")
    u = S[full] / n[full]
    sd = u.std(0, ddof=1)
    group = max(1, int(round(group_s / window_s)))
    zm = u / sd
    G = len(zm) // group
    inflation = (group * zm[:G * group].reshape(G, group, -1).mean(1).var(0, ddof=1) if G >= 2 and group > 1
                 else np.ones(len(sd)))
    scatter = np.maximum(Q[full] - S[full] ** 2 / n[full], 0.0)
    within = np.sqrt(scatter.sum(0) / np.maximum(n[full] - 1.0, 0.0).sum(0))
    T = window_statistic(S[full], Q[full], n[full], within, sd).sum(1)
    d = n[full].sum(1)
    scale = float(np.var(T / np.sqrt(d), ddof=1) / 2.0)       # Var(T) / (2 d), per window's own d
    return Calibration(tuple(signals), bias, sigma, within, sd, np.maximum(inflation, 1.0), max(scale, 1.0),
                       int(full.sum()), np.median(n[full], 0), group, inflation, scale)


# ------------------------------------------------------------------ the detector
@dataclass
class Detection:
    """A detection: at time ``t`` (the end of the window that crossed), ``signals`` the signals that crossed
    (a CUSUM over ``h``, or the chi-square's largest terms, :meth:`Detector.update`), ``tests`` which tests
    fired (``"chi2"``, ``"cusum"``), ``chi2`` and ``chi2_threshold`` (the window's statistic and its threshold),
    ``cusum`` ({signal: max(g+, g-)} of the signals crossed or at :data:`PATTERN_FRACTION` of ``h``, before the
    restart), ``cusum_threshold`` ``h``; ``pattern`` the signals the kind is guessed from and ``kind``, ``guess``
    the first guess (:func:`guess_kind`)."""

    t: float
    signals: tuple[str, ...]
    tests: tuple[str, ...]
    chi2: float
    chi2_threshold: float
    cusum: dict
    cusum_threshold: float
    pattern: tuple[str, ...]
    kind: str
    guess: str

    def as_dict(self) -> dict:
        return {"t": self.t, "signals": list(self.signals), "tests": list(self.tests), "chi2": self.chi2,
                "chi2_threshold": self.chi2_threshold, "cusum": dict(self.cusum),
                "cusum_threshold": self.cusum_threshold, "pattern": list(self.pattern), "kind": self.kind,
                "guess": self.guess}


def guess_kind(pattern, scores: dict | None = None, rigid_misfit: float | None = None) -> tuple[str, str]:
    """The first guess at a detection's kind from the signals that left the envelope (``pattern``):
    ``(kind, words)``. A wheel whose score (``scores``: its mean squared normalised innovation in the window,
    1 nominal) is :data:`DOMINANCE` times every other wheel's (or the nominal 1) stands alone: the others
    move with it through the chassis. One wheel's speed alone: ``"wheel"``, that wheel's motor or roller; one
    wheel and the pose: ``"wheel slip"``, that wheel slipping; several wheels whose innovations disagree with
    any rigid motion of the chassis (``rigid_misfit``: the share of the wheels' window-mean innovation in the
    null space of eq. (4)'s ``E^T``, at least :data:`MISFIT`): ``"wheel slip"``, a wheel slipping or its
    rollers; three or four wheels, or two and the pose: ``"body"``, the mass (a payload) or the floor; the pose
    alone: ``"pose"``, the pose sensor or an external force; else ``"unknown"``."""
    wheels = [s for s in WHEELS if s in pattern]
    pose = [s for s in POSE if s in pattern]
    if scores is not None and len(wheels) >= 2:
        ranked = sorted(wheels, key=lambda s: -scores.get(s, 0.0))
        if scores.get(ranked[0], 0.0) >= DOMINANCE * max(scores.get(ranked[1], 0.0), 1.0):
            wheels = ranked[:1]
    if len(wheels) >= 2 and rigid_misfit is not None and rigid_misfit >= MISFIT:
        return "wheel slip", "a wheel slipping, or its rollers: the wheel speeds disagree with any rigid motion"
    if len(wheels) == 1 and not pose:
        return "wheel", f"wheel {wheels[0][1]}: its motor or roller"
    if len(wheels) == 1:
        return "wheel slip", f"wheel {wheels[0][1]} slipping (its roller or the floor under it)"
    if len(wheels) >= 3 or (len(wheels) == 2 and pose):
        return "body", "the mass (a payload) or the floor"
    if pose and not wheels:
        return "pose", "the pose alone: the pose sensor or an external force"
    return "unknown", "signals " + ", ".join(pattern)


class Detector:
    """The detector of the module doc over ``signals`` (names: ``x``, ``y``, ``theta``, ``w1``..``w4`` are the ones
    :func:`guess_kind` reads). ``noise``: per-sample standard deviation of each signal's innovation (a dict by
    name or a sequence), used where no ``calibration`` is given; ``dt``: the stream's sample period [s] (a
    number or one per signal: the samples a window expects, :meth:`state`); ``window_s``: the window;
    ``false_alarms_per_hour``: the rate the thresholds are set for; ``drift``: the CUSUM's reference ``k``;
    ``calibration``: a :class:`Calibration` of these signals; ``wheel_null``: the wheel-speed direction no rigid
    motion of the chassis makes (the null space of eq. (4)'s ``E^T``, :func:`mecanum_twin.live.predict.
    wheel_null`), which :func:`guess_kind` reads as a slip.

    :meth:`update` takes one sample's innovation vector at a time (NaN where a signal was not sampled) and
    returns the detections of the window it closed."""

    def __init__(self, signals, noise=None, dt=0.001, window_s: float = WINDOW_S,
                 false_alarms_per_hour: float = FALSE_ALARMS_PER_HOUR, *, drift: float = DRIFT,
                 calibration: Calibration | None = None, wheel_null=None):
        self.signals = tuple(signals)
        self.wheel_null = None if wheel_null is None else np.asarray(wheel_null, float) / np.linalg.norm(wheel_null)
        self._wheels = [self.signals.index(s) for s in WHEELS] if set(WHEELS) <= set(self.signals) else None
        m = len(self.signals)
        if not window_s > 0:
            raise ValueError(f"window_s {window_s!r}; allowed: > 0")
        self.window_s, self.drift, self.rate = float(window_s), float(drift), float(false_alarms_per_hour)
        self.dt = np.broadcast_to(np.asarray([dt[s] for s in self.signals] if isinstance(dt, dict) else dt, float),
                                  (m,)).copy()
        self.calibration = calibration
        if calibration is not None:
            if tuple(calibration.signals) != self.signals:
                raise ValueError(f"calibration of {calibration.signals}; allowed: one of {self.signals}")
            self.bias, self.sigma = calibration.bias.copy(), calibration.sigma.copy()
            self.inflation, self.c = calibration.inflation.copy(), float(calibration.chi2_scale)
        else:
            if noise is None:
                raise ValueError("Detector: give noise (per-sample sd per signal) or a calibration")
            sigma = np.asarray([noise[s] for s in self.signals] if isinstance(noise, dict) else noise, float)
            if sigma.shape != (m,) or not (sigma > 0).all():
                raise ValueError(f"noise {noise!r}; allowed: {m} standard deviations > 0, one per signal")
            self.bias, self.sigma, self.inflation, self.c = np.zeros(m), sigma, np.ones(m), 1.0
        self.alpha, self.arl0 = budget(self.rate, self.window_s, m)
        self.h = cusum_threshold(self.arl0, self.drift)
        self._thresholds: dict[int, float] = {}
        self.reset()

    def reset(self) -> None:
        """Every statistic back to its start (the next sample opens a window)."""
        m = len(self.signals)
        self.g_pos, self.g_neg = np.zeros(m), np.zeros(m)
        self._sum, self._sq, self._n = np.zeros(m), np.zeros(m), np.zeros(m)
        self._terms = np.zeros(m)   # the last closed window's chi-square terms per signal
        self._j = None          # the open window's index
        self._t0 = None
        self.last_v = np.full(m, np.nan)
        self.last_chi2, self.last_dof = 0.0, 0
        self.windows = 0
        self.detections: list[Detection] = []

    def chi2_threshold(self, dof: int) -> float:
        """The chi-square threshold of a window of ``dof`` samples (:func:`scaled_chi2_threshold`)."""
        dof = int(dof)
        if dof not in self._thresholds:
            self._thresholds[dof] = scaled_chi2_threshold(self.alpha, dof, self.c)
        return self._thresholds[dof]

    def window_sd(self, n) -> np.ndarray:
        """The standard deviation of a window mean of ``n`` (m,) samples per signal: calibrated, else white."""
        if self.calibration is not None:
            return self.calibration.sd
        return self.sigma / np.sqrt(np.asarray(n, float))

    def update(self, t: float, innovation) -> list[Detection]:
        """One sample's innovation (m,) at time ``t``; the detections of the window it closed (at most one: a
        pause longer than a window closes the open one and skips the empty ones)."""
        e = np.asarray(innovation, float)
        if self._t0 is None:
            self._t0 = float(t)
        j = math.floor((float(t) - self._t0) / self.window_s + 1e-9)
        out = []
        if self._j is not None and j != self._j:
            det = self._close(self._t0 + (self._j + 1) * self.window_s)
            if det is not None:
                out.append(det)
        if self._j != j:
            self._sum[:], self._sq[:], self._n[:] = 0.0, 0.0, 0.0
            self._j = j
        ok = np.isfinite(e)
        z = np.where(ok, e - self.bias, 0.0)
        self._sum += z
        self._sq += z * z
        self._n += ok
        return out

    def run(self, t, innovations) -> list[Detection]:
        """:meth:`update` over a whole stream at once (``t`` (N,), ``innovations`` (N, m)), its window sums
        vectorised (:func:`window_sums`, summed in the samples' order): the same detections, the same state
        after (the last window left open)."""
        t = np.asarray(t, float)
        e = np.asarray(innovations, float)
        if not len(t):
            return []
        if self._j is not None:          # a window open from update(): this stream goes on from it
            raise ValueError("Detector.run: after update(); allowed: run on a detector just made or reset")
        self._t0 = float(t[0])
        j = window_index(t, self.window_s, self._t0)
        ok = np.isfinite(e)
        z = np.where(ok, e - self.bias, 0.0)
        s, _ = window_sums(j, z)
        q, _ = window_sums(j, z * z)
        n, _ = window_sums(j, ok.astype(float))
        out = []
        present = np.unique(j)
        for a in present[:-1]:
            self._sum[:], self._sq[:], self._n[:] = s[a], q[a], n[a]
            det = self._close(self._t0 + (int(a) + 1) * self.window_s)
            if det is not None:
                out.append(det)
        last = int(present[-1])
        self._sum[:], self._sq[:], self._n[:] = s[last], q[last], n[last]
        self._j = last
        return out

    def _close(self, t_end: float) -> Detection | None:
        """The open window's statistics (module doc) and its detection, if any."""
        sampled = self._n > 0
        self.windows += 1
        if not sampled.any():
            return None
        idx = np.flatnonzero(sampled)
        dof = int(self._n.sum())
        cal = self.calibration
        self._terms = window_statistic(self._sum, self._sq, self._n, self.sigma if cal is None else cal.within,
                                       None if cal is None else cal.sd)
        T = float(self._terms.sum())
        self.last_chi2, self.last_dof = T, dof
        mean = self._sum[idx] / self._n[idx]
        v = mean / self.window_sd(self._n)[idx] / np.sqrt(self.inflation[idx])
        self.last_v = np.full(len(self.signals), np.nan)
        self.last_v[idx] = v
        self.g_pos[idx] = np.maximum(0.0, self.g_pos[idx] + v - self.drift)
        self.g_neg[idx] = np.maximum(0.0, self.g_neg[idx] - v - self.drift)
        g = np.maximum(self.g_pos, self.g_neg)
        crossed = np.flatnonzero(g > self.h)
        tests, names = [], set()
        chi_h = self.chi2_threshold(dof)
        if T > chi_h:
            tests.append("chi2")
            names |= self._chi2_signals(idx)
        if crossed.size:
            tests.append("cusum")
            names |= {self.signals[i] for i in crossed}
        if not tests:
            return None
        near = {self.signals[i] for i in np.flatnonzero(g >= PATTERN_FRACTION * self.h)}
        pattern = tuple(s for s in self.signals if s in names | near)
        kind, guess = guess_kind(pattern, dict(zip(self.signals, self._scores())), self._misfit())
        det = Detection(t=float(t_end), signals=tuple(s for s in self.signals if s in names), tests=tuple(tests),
                        chi2=T, chi2_threshold=chi_h, cusum={self.signals[i]: float(g[i]) for i in range(len(g))
                                                             if self.signals[i] in names | near},
                        cusum_threshold=self.h, pattern=pattern, kind=kind, guess=guess)
        self.g_pos[crossed] = 0.0
        self.g_neg[crossed] = 0.0
        self.detections.append(det)
        return det

    def _misfit(self) -> float | None:
        """The share of the wheels' window-mean innovation (bias removed) along ``wheel_null``: off every rigid
        motion; None without the vector or a wheel unsampled."""
        if self.wheel_null is None or self._wheels is None or not (self._n[self._wheels] > 0).all():
            return None
        u = self._sum[self._wheels] / self._n[self._wheels]
        uu = float(u @ u)
        return float((self.wheel_null @ u) ** 2 / uu) if uu > 0 else None

    def _scores(self) -> np.ndarray:
        """Each signal's share of the window's chi-square: its terms over its samples (1 nominal)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self._n > 0, self._terms / self._n, 0.0)

    def _chi2_signals(self, idx) -> set[str]:
        """The chi-square's signals: those whose own terms are over their own threshold (its samples, the same
        ``alpha`` and ``c``), else the one with the largest share."""
        big = {self.signals[i] for i in idx
               if self._terms[i] > scaled_chi2_threshold(self.alpha, self._n[i], self.c)}
        return big or {self.signals[int(np.argmax(self._scores()))]}

    def state(self) -> dict:
        """For the viewer: each signal's last normalised window mean ``v`` and CUSUM ``g+``, ``g-``, the thresholds,
        the last window's chi-square, its samples and its threshold, the windows closed and the detections."""
        return {"signals": list(self.signals), "v": self.last_v.tolist(), "g_pos": self.g_pos.tolist(),
                "g_neg": self.g_neg.tolist(), "cusum_threshold": self.h, "chi2": self.last_chi2,
                "chi2_dof": self.last_dof,
                "chi2_threshold": self.chi2_threshold(self.last_dof) if self.last_dof else None,
                "chi2_scale": self.c, "window_s": self.window_s,
                "samples_per_window": (self.window_s / self.dt).tolist(), "alpha_per_window": self.alpha,
                "cusum_arl0_windows": self.arl0, "false_alarms_per_hour": self.rate, "windows": self.windows,
                "detections": len(self.detections)}


__all__ = ["MISFIT", "Detector", "Detection", "Calibration", "calibrate", "window_index", "window_sums", "window_means",
           "window_statistic", "guess_kind", "chi2_threshold", "scaled_chi2_threshold", "siegmund_arl",
           "cusum_threshold", "budget", "WINDOW_S", "FALSE_ALARMS_PER_HOUR"]
