"""The figures of merit a gyroscope datasheet gives, computed from rate signals (no ROS).

Rates are in rad/s, times in seconds of *physical* time; the datasheet units are converted
here: angle random walk in °/√h, bias instability in °/h, bandwidth in Hz. The Allan
deviation is allantools' overlapping ADEV of the rate samples (``data_type="freq"``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import allantools
import numpy as np
from numpy.typing import NDArray

from gyro_sim.core.model import Vector
from gyro_sim.core.parameters import as_float
from gyro_sim.core.signals import sine_response
from gyro_sim.loop.config import LoopConfig

__all__ = ["AllanResult", "Bandwidth", "ScaleFactor", "allan", "bandwidth", "scale_factor", "sine_response"]

DEG = 180.0 / np.pi
BIAS_INSTABILITY_FACTOR = 0.664
"""Flicker floor of the Allan deviation = 0.664 × the bias instability (IEEE Std 952)."""
WHITE_FROM_MEMORIES = 20.0
"""The ARW is fitted from τ = this many output memories on: below, the output's low-pass bends the
−1/2 line down (at 5 memories the 1,000 s datasheet read 0.249 °/√h where the plateau is 0.26)."""


LOCK_TIME = {"ftr": 100.0}
"""Time (non-dimensional, 1/ω0) a law takes from rest before its rate output means anything: law ftr's
PLL and AGC lock (~6 ms) and its demodulator's memory (10 ms) forgets the start (e^−9)."""
START_MEMORIES = 5.0
"""Output memories (``estimator.output_time``) left out after the start-up, for the output to forget it."""


def efficiency_interval(limit: float, arw_interval: tuple[float, float]) -> tuple[float, float]:
    """The 68 % interval of an efficiency limit / ARW from the ARW's (the same units): its ends turned over."""
    return limit / arw_interval[1], limit / arw_interval[0]


def allan_start_s(cfg: LoopConfig) -> float:
    """The start-up every Allan deviation of the rate output leaves out [s of physical time].

    ``estimator.prior_time`` + the law's ``LOCK_TIME`` + ``START_MEMORIES`` output memories: the
    first samples carry the estimate's convergence from its prior (the gradient law's Ω̂ starts at
    −3,016 rad/s for a 10 rad/s rate), and one such sample in the fit put FTR's ARW at 1.3 °/√h where
    the rest of the run gives 0.086 (its limit: 0.0857).
    """
    omega0 = cfg.physical.omega0
    return ((as_float(cfg.values["estimator.prior_time"]) + LOCK_TIME.get(cfg.law.name, 0.0)) / omega0
            + START_MEMORIES * as_float(cfg.values["estimator.output_time"]) / omega0)


def allan_start_samples(cfg: LoopConfig, sample_rate_hz: float) -> int:
    """The rate-output samples (``sample_rate_hz`` a second) that ``allan_start_s`` leaves out."""
    return int(math.ceil(allan_start_s(cfg) * sample_rate_hz - 1e-9))


def output_allan(rate: Vector, sample_rate_hz: float, cfg: LoopConfig) -> AllanResult:
    """The one ARW procedure of every tool: ``allan`` of the rate output past its start-up.

    The samples from ``allan_start_s`` on; the ARW fitted from ``WHITE_FROM_MEMORIES`` output memories on.

    Args:
        rate: The rate output [rad/s] from the run's start, ``sample_rate_hz`` samples a second.
        sample_rate_hz: [Hz of physical time].
        cfg: The run (its law, prior time and output memory).
    """
    start = allan_start_samples(cfg, sample_rate_hz)
    memory_s = as_float(cfg.values["estimator.output_time"]) / cfg.physical.omega0
    return allan(np.asarray(rate)[start:], sample_rate_hz, white_from_s=WHITE_FROM_MEMORIES * memory_s)


@dataclass(frozen=True)
class ScaleFactor:
    """A linear fit of the output against the input rate over a staircase.

    Attributes:
        scale_factor: Slope (1 = ideal).
        bias: Intercept [rad/s].
        nonlinearity_ppm: Largest residual of the fit, in ppm of the full scale.
        residuals: Residual per level [rad/s].
    """

    scale_factor: float
    bias: float
    nonlinearity_ppm: float
    residuals: Vector


def scale_factor(true_rates: Vector, measured: Vector, full_scale: float) -> ScaleFactor:
    """Fit measured = SF · true + bias; the nonlinearity is max |residual| / full scale [ppm]."""
    a = np.vstack([true_rates, np.ones_like(true_rates)]).T
    (sf, bias), *_ = np.linalg.lstsq(a, measured, rcond=None)
    residuals = measured - (sf * true_rates + bias)
    return ScaleFactor(float(sf), float(bias), float(np.abs(residuals).max() / full_scale * 1e6), residuals)


@dataclass(frozen=True)
class Bandwidth:
    """The rate channel's −3 dB frequency and its low-frequency group delay.

    Attributes:
        f3db_hz: Where the amplitude ratio crosses 1/√2 (log-interpolated); NaN if not reached.
        group_delay_s: −dφ/dω between the two lowest frequencies [s].
    """

    f3db_hz: float
    group_delay_s: float


def bandwidth(freqs_hz: Vector, ratios: Vector, phases_deg: Vector) -> Bandwidth:
    """−3 dB frequency and group delay from a set of sine responses (frequencies ascending)."""
    level = 1.0 / np.sqrt(2.0)
    f3db = float("nan")
    below = np.flatnonzero(ratios < level)
    if below.size and below[0] > 0:
        i = below[0]
        lf, lr = np.log(freqs_hz[i - 1 : i + 1]), np.log(ratios[i - 1 : i + 1])
        f3db = float(np.exp(np.interp(np.log(level), lr[::-1], lf[::-1])))
    phase = np.unwrap(np.radians(phases_deg))
    delay = -(phase[1] - phase[0]) / (2.0 * np.pi * (freqs_hz[1] - freqs_hz[0]))
    return Bandwidth(f3db, float(delay))


@dataclass(frozen=True)
class AllanResult:
    """The Allan deviation of a rate signal and what a datasheet reads off it (IEEE Std 952).

    Attributes:
        taus_s: Averaging times [s].
        adev_rad_s: Overlapping Allan deviation [rad/s].
        edf: Equivalent degrees of freedom of each point (Greenhall, white rate noise).
        arw_deg_sqrt_h: Angle random walk N = σ(1 s) of the −1/2 line fitted to the white region
            (σ(τ)·√τ averaged in log with the points' EDF as weights), in °/√h.
        arw_interval_deg_sqrt_h: Its 68 % interval: the χ² interval of the fit's most certain point
            (conservative: the octave points overlap, so their EDF do not add).
        bias_instability_deg_h: The flicker floor's level / 0.664 in °/h where ``flicker`` (its points'
            mean in log), else the minimum's / 0.664: an upper bound of any flicker floor.
        minimum_deg_h: The raw minimum of σ(τ) [°/h] and ``minimum_tau_s`` its τ [s].
        floor_reached: True if σ(τ) rises significantly after the minimum: a later point's 68 % interval
            lies wholly above the minimum's (``rise_is_significant``); one rising point of EDF 3 is not.
        flicker: True if the curve has a flicker (zero-slope) region: |d log σ / d log τ| < 0.25 over at
            least three consecutive octave points of EDF ≥ 10 (``flicker_region``; IEEE 952: the ÷0.664 is
            flicker's; with fewer degrees of freedom a slope is noise).
        rate_random_walk_deg_h_sqrt_h: K = σ(τ)·√(3/τ) on the +1/2 slope past the minimum in °/h/√h,
            NaN where the curve never rises at +1/2.
        bias_instability_interval_deg_h: The 68 % interval of the bias instability: on a flicker floor
            ``floor_spread`` of its region (flicker EDF), else the minimum point's χ² interval.
        rate_random_walk_interval_deg_h_sqrt_h: The 68 % interval of K from the rising points' median
            EDF for a rate random walk (Greenhall's, α = −2; NaN where the curve never rises at +1/2).
    """

    taus_s: Vector
    adev_rad_s: Vector
    edf: Vector
    arw_deg_sqrt_h: float
    arw_interval_deg_sqrt_h: tuple[float, float]
    bias_instability_deg_h: float
    minimum_deg_h: float
    minimum_tau_s: float
    floor_reached: bool
    rate_random_walk_deg_h_sqrt_h: float
    bias_instability_interval_deg_h: tuple[float, float] = (math.nan, math.nan)
    rate_random_walk_interval_deg_h_sqrt_h: tuple[float, float] = (math.nan, math.nan)
    flicker: bool = False

    @property
    def measured(self) -> bool:
        """Is ``bias_instability_deg_h`` a measured flicker floor, not an upper bound?"""
        return self.flicker


FLAT_SLOPE, FLAT_POINTS, FLAT_EDF = 0.25, 3, 10.0
"""A flicker region: |local slope| below FLAT_SLOPE over at least FLAT_POINTS consecutive octave points,
each of EDF ≥ FLAT_EDF."""


def rise_is_significant(adev: Vector, edf: Vector, i: int) -> bool:
    """Does some point after the minimum ``i`` have its 68 % χ² interval wholly above the minimum's?"""
    _, high = allantools.confidence_interval(float(adev[i]), float(edf[i]))
    return any(allantools.confidence_interval(float(adev[j]), float(edf[j]))[0] > high
               for j in range(i + 1, len(adev)))


def flicker_region(slope: Vector, edf: Vector, usable: NDArray[np.bool_] | None = None) -> NDArray[np.int64]:
    """The longest run of at least ``FLAT_POINTS`` consecutive points of |slope| < ``FLAT_SLOPE`` (empty: none).

    Only points of EDF ≥ ``FLAT_EDF`` count: the last octaves' few degrees of freedom make any slope; and only
    ``usable`` ones (τ past the output's own memory, which flattens the curve below it: a "floor" of 423 °/h
    at τ = 10–40 ms of a 10 ms output was read as flicker).
    """
    flat = (np.abs(slope) < FLAT_SLOPE) & (np.asarray(edf) >= FLAT_EDF)
    if usable is not None:
        flat &= usable
    best: list[int] = []
    run: list[int] = []
    for j, on in enumerate(flat):
        run = [*run, j] if on else []
        if len(run) > len(best):
            best = run
    return np.array(best if len(best) >= FLAT_POINTS else [], dtype=np.int64)


def allan(rate: Vector, sample_rate_hz: float, white_from_s: float = 0.0) -> AllanResult:
    """Allan deviation of ``rate`` [rad/s] sampled at ``sample_rate_hz`` (allantools, octave τ).

    Args:
        rate: The rate samples.
        sample_rate_hz: Their rate [Hz of physical time].
        white_from_s: The ARW is fitted on τ ≥ this (past the output filter's own time constant),
            on the points whose local slope is within ±0.1 of −1/2.
    """
    samples = np.asarray(rate, dtype=float)
    taus, adev, _, _ = allantools.oadev(samples, rate=sample_rate_hz, data_type="freq", taus="octave")
    taus, adev = np.asarray(taus, dtype=float), np.asarray(adev, dtype=float)
    m = np.rint(taus * sample_rate_hz).astype(int)
    return allan_figures(taus, adev, greenhall_edf(m, len(samples), WHITE_RATE), white_from_s,
                         greenhall_edf(m, len(samples), RANDOM_WALK_RATE), greenhall_edf(m, len(samples), FLICKER_RATE))


WHITE_RATE, FLICKER_RATE, RANDOM_WALK_RATE = 0, -1, -2
"""The α of white rate noise (the −1/2 slope), of flicker (the floor) and of a rate random walk (the +1/2 slope),
for the EDF."""


def floor_spread(edf_flicker: Vector) -> float:
    """The relative 1σ of a flicker floor read as the mean of log σ over its region's points (their flicker EDF).

    The points overlap: neighbours an octave apart share most of their data, points two octaves apart
    little. So the floor's spread is taken as that of the mean of every other point, from the least
    certain one down, as if those were independent: √(Σ 1/(2·EDF_i))/n over them. Over white + 1/f runs
    of the model's generator (``gyro_sim.core.flicker``; 2¹⁵–2¹⁸ samples, white at 0.1–3× the floor) the
    interval floor·e^{±spread} covered the exact floor in 65–70 % of 280 runs (test_figures_of_merit);
    the most certain point's EDF gave 3–20 %, the region's median point's 41–63 %, all points as
    independent 50–53 %, every third point 80–88 %.
    """
    picked = np.asarray(edf_flicker, dtype=float)[::-1][::2]
    return float(np.sqrt(np.sum(1.0 / (2.0 * picked))) / len(picked))


def greenhall_edf(m: NDArray[np.int64], samples: int, alpha: int) -> Vector:
    """Greenhall's EDF of the overlapping Allan variance at averaging factors ``m`` for noise of ``alpha``.

    A rate random walk's points have fewer degrees of freedom than white noise's at the same τ
    (0.6× at τ = 1/8 of the run). K's 68 % interval covered the truth, over 342 runs of white noise and a
    random walk (``test_figures_of_merit``): 54 % with white noise's EDF of its most certain point, 63 % with a
    random walk's, 71 % with the random walk's EDF of the rising points' median (the rule), 79 % of their least.
    """
    return np.array([allantools.edf_greenhall(alpha=alpha, d=2, m=int(mi), N=samples, overlapping=True)
                     for mi in m], dtype=float)


def _interval(value: float, sigma: float, edf: float) -> tuple[float, float]:
    """The 68 % χ² interval of a figure proportional to the Allan deviation ``sigma`` with ``edf``."""
    low, high = allantools.confidence_interval(sigma, edf)
    return float(low / sigma * value), float(high / sigma * value)


def allan_figures(taus: Vector, adev: Vector, edf: Vector, white_from_s: float = 0.0,
                  edf_walk: Vector | None = None, edf_flicker: Vector | None = None) -> AllanResult:
    """What a datasheet reads off an Allan deviation σ(τ) [rad/s] with its points' EDF (see ``allan``).

    ``edf`` is white rate noise's (the ARW's and the minimum's intervals), ``edf_walk`` a rate random
    walk's (the interval of K), ``edf_flicker`` flicker's (the interval of a flicker floor,
    ``floor_spread``); each ``edf`` if not given.
    """
    walk_edf = edf if edf_walk is None else edf_walk
    flicker_edf = edf if edf_flicker is None else edf_flicker
    use = taus >= white_from_s
    slope = np.gradient(np.log(adev), np.log(taus))
    white = use & (np.abs(slope + 0.5) < 0.1)
    if not white.any():
        white = use
    n_white = adev[white] * np.sqrt(taus[white])  # N in rad/s·√s at each point
    arw = float(np.exp(np.average(np.log(n_white), weights=edf[white])))
    best = int(np.argmax(np.where(white, edf, -1.0)))
    low, high = allantools.confidence_interval(adev[best], edf[best])
    scale = DEG * 60.0 * arw / adev[best]  # the fit's N moves with the best point's interval
    i = int(np.argmin(adev))
    rising = (np.arange(len(adev)) > i) & (np.abs(slope - 0.5) < 0.15)
    rrw = float(np.exp(np.mean(np.log(adev[rising] * np.sqrt(3.0 / taus[rising]))))) if rising.any() else float("nan")
    rrw_deg = rrw * DEG * 3600.0 * 60.0
    rrw_interval = (math.nan, math.nan)
    if rising.any():
        # the rising points' median EDF: K is their mean, and they overlap (their EDF do not add)
        rrw_interval = _interval(rrw_deg, 1.0, float(np.median(walk_edf[rising])))
    # the bias instability: the flicker floor's level / 0.664 (its points' mean in log, ``floor_spread``), or
    # the minimum's / 0.664 as an upper bound (the minimum point's interval)
    region = flicker_region(slope, edf, use)
    if len(region):
        bias = float(np.exp(np.mean(np.log(adev[region])))) / BIAS_INSTABILITY_FACTOR * DEG * 3600.0
        spread = floor_spread(flicker_edf[region])
        bias_interval = (bias * math.exp(-spread), bias * math.exp(spread))
    else:
        bias = float(adev[i]) / BIAS_INSTABILITY_FACTOR * DEG * 3600.0
        bias_interval = _interval(bias, float(adev[i]), float(edf[i]))
    return AllanResult(taus, adev, edf, arw * DEG * 60.0, (float(low * scale), float(high * scale)),
                       bias, float(adev[i] * DEG * 3600.0), float(taus[i]), rise_is_significant(adev, edf, i),
                       rrw_deg, bias_interval, rrw_interval, bool(len(region)))
