"""Incremental encoders: quantised counts, imperfections, time-stamped edges.

An optical incremental encoder has a disc with ``lines_per_rev`` lines; the decoder
counts one, two or four edges per line (the quadrature factor), so the shaft angle is
known to one count pitch ``2 pi / (lines * factor)`` (thesis Eq. 1 and Eq. 12 turn counts
into distance and angle). Real encoders add three errors the thesis blames for noisy
speed (Sec. 2.1.3, 4.4) and that Merry et al. (Mechatronics 20, 2010) model:

* **uneven line spacing**: each edge sits a little off its nominal angle, by a fixed
  amount per line (the same on every revolution);
* **eccentricity**: the disc is mounted off-centre, so the angle it reports is the true
  angle plus ``A sin(theta + phi)`` (a once-per-revolution error);
* **missed counts**: the read-out cannot resolve edges closer together than
  ``1 / max_count_rate_hz``; above that rate edges are lost and the count falls behind.

A capture unit can also time-stamp every edge with a free-running clock
(``capture_clock_hz``, 10 MHz like the counter/timer of the thesis's PCI-1711 card):
the time stamp is the clock's tick count at the edge, so it is late by less than one
tick. The speed estimators of ``indoorloc.estimators.speed`` use these edges.

Counts are referred to the shaft angle 0 (the counter was cleared there), so
:meth:`IncrementalEncoder.counts` of an ideal encoder is ``floor(theta / pitch)``.
Feeding a stream in chunks gives the same result as feeding it at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..robot import PIONEER_3DX

__all__ = ["EncoderParams", "IncrementalEncoder", "WheelEncoder", "count_increments"]


@dataclass(frozen=True)
class EncoderParams:
    """Every parameter of the encoder model. Defaults: the Pioneer 3-DX motor encoders."""

    lines_per_rev: int = PIONEER_3DX.encoder_ticks_per_rev
    """Lines on the disc (P3-DX: 500; the thesis's speed rig: 512)."""
    quadrature_factor: int = 1
    """Edges counted per line: 1 (rising A), 2 (both A edges) or 4 (A and B, both edges).
    The P3-DX reports 500 ticks per motor revolution (``robot.py``), so 1 by default."""
    edge_position_std_counts: float = 0.01
    """Std of each edge's fixed position error, in count pitches (uneven lines). 0.01
    pitch is 3.6 electrical degrees, the typical cycle error of a good kit encoder."""
    eccentricity_rad: float = 3e-4
    """Amplitude A of the once-per-revolution angle error (a disc 3 um off-centre at
    10 mm radius)."""
    eccentricity_phase_rad: float = 0.0
    """Phase phi of the eccentricity error ``A sin(theta + phi)``."""
    max_count_rate_hz: float = 100e3
    """Edges closer together than ``1 / max_count_rate_hz`` are lost (typical optical
    encoder: 100 kHz). ``math.inf`` = never."""
    capture_clock_hz: float = 10e6
    """Clock that time-stamps edges (PCI-1711 counter clock: 10 MHz)."""

    def __post_init__(self):
        if int(self.lines_per_rev) != self.lines_per_rev or self.lines_per_rev < 1:
            raise ValueError(
                f"EncoderParams.lines_per_rev must be a positive integer, got {self.lines_per_rev}"
            )
        if self.quadrature_factor not in (1, 2, 4):
            raise ValueError(
                f"EncoderParams.quadrature_factor must be 1, 2 or 4, got {self.quadrature_factor}"
            )
        if not 0.0 <= self.edge_position_std_counts <= 0.1:
            # Above 0.1 pitch the clipped normal (|error| < 0.45 pitch, edges stay in
            # order) is no longer a normal distribution.
            raise ValueError(
                "EncoderParams.edge_position_std_counts must be in [0, 0.1], "
                f"got {self.edge_position_std_counts}"
            )
        if not 0.0 <= self.eccentricity_rad < 0.5:
            raise ValueError(
                f"EncoderParams.eccentricity_rad must be in [0, 0.5), got {self.eccentricity_rad}"
            )
        if not self.max_count_rate_hz > 0:
            raise ValueError(
                f"EncoderParams.max_count_rate_hz must be positive, got {self.max_count_rate_hz}"
            )
        if not (self.capture_clock_hz > 0 and math.isfinite(self.capture_clock_hz)):
            raise ValueError(
                f"EncoderParams.capture_clock_hz must be positive, got {self.capture_clock_hz}"
            )

    @property
    def counts_per_rev(self) -> int:
        return int(self.lines_per_rev) * int(self.quadrature_factor)

    @property
    def rad_per_count(self) -> float:
        """Count pitch: the angle of one count (thesis Eq. 12: ``2 pi / R``)."""
        return 2.0 * math.pi / self.counts_per_rev

    def ideal(self) -> EncoderParams:
        """The same resolution without any imperfection."""
        return EncoderParams(
            lines_per_rev=self.lines_per_rev,
            quadrature_factor=self.quadrature_factor,
            edge_position_std_counts=0.0,
            eccentricity_rad=0.0,
            max_count_rate_hz=math.inf,
            capture_clock_hz=self.capture_clock_hz,
        )


def count_increments(counts, previous: int | None = None) -> np.ndarray:
    """Per-sample increments of cumulative counts (the ``N_L``, ``N_R`` of Eq. 1).

    ``previous`` is the count before the first sample (None: the first increment is 0).
    """
    c = np.asarray(counts, dtype=np.int64)
    first = c[:1] if previous is None else np.array([previous], dtype=np.int64)
    return np.diff(c, prepend=first)


class IncrementalEncoder:
    """One encoder on a shaft; keeps the state a stream needs between calls.

    Parameters
    ----------
    params : EncoderParams
    rng : numpy.random.Generator
        Draws this unit's edge position errors at construction (fixed afterwards: the
        lines are where they are).
    """

    def __init__(self, params: EncoderParams, rng: np.random.Generator):
        self.params = params
        n = params.counts_per_rev
        err = params.edge_position_std_counts * rng.standard_normal(n)
        self.edge_error_counts = np.clip(err, -0.45, 0.45)
        """Fixed position error of each edge of one revolution, in count pitches."""
        self.zero_edge = int(self._raw(self.disc_angle(np.zeros(1)))[0])
        """Index of the last edge at or below shaft angle 0, where the counter reads 0:
        a count ``c`` means edge ``c + zero_edge`` was the last one passed."""
        self._missed = 0  # signed sum of edges lost so far
        self._last_count: int | None = None
        self._last_t: float | None = None
        self._last_disc: float | None = None
        self._last_edge_t = -math.inf

    # -- geometry --------------------------------------------------------------------
    def disc_angle(self, shaft_angle_rad) -> np.ndarray:
        """The angle the disc reports: shaft angle plus the eccentricity error."""
        p = self.params
        th = np.asarray(shaft_angle_rad, dtype=float)
        return th + p.eccentricity_rad * np.sin(th + p.eccentricity_phase_rad)

    def edge_angle(self, index) -> np.ndarray:
        """Disc angle of edge ``index`` (any integer; edges repeat every revolution)."""
        j = np.asarray(index, dtype=np.int64)
        n = self.params.counts_per_rev
        return (j + self.edge_error_counts[np.mod(j, n)]) * self.params.rad_per_count

    def _raw(self, disc_rad) -> np.ndarray:
        """Index of the last edge at or below each disc angle (errors < half a pitch)."""
        k = np.floor(np.asarray(disc_rad) / self.params.rad_per_count).astype(np.int64)
        return (
            k - 1 + (disc_rad >= self.edge_angle(k)) + (disc_rad >= self.edge_angle(k + 1))
        ).astype(np.int64)

    # -- counts ----------------------------------------------------------------------
    def counts(self, shaft_angle_rad, t_s=None) -> np.ndarray:
        """Cumulative counts at each sample.

        Parameters
        ----------
        shaft_angle_rad : array (N,)
            Shaft angle (rad) at the samples.
        t_s : array (N,), optional
            Sample times (s), increasing across calls. Only with times can edges be
            lost above ``max_count_rate_hz``; without them the count is the position's.

        Returns
        -------
        array (N,) of int64
        """
        th = _as_1d(shaft_angle_rad, "shaft_angle_rad")
        if t_s is None:
            out = self._raw(self.disc_angle(th)) - self.zero_edge - self._missed
        else:
            t = _as_1d(t_s, "t_s")
            if t.shape != th.shape:
                raise ValueError(f"t_s and shaft_angle_rad differ in shape: {t.shape}, {th.shape}")
            start = self._current_count(th[:1])
            _, sign, kept, interval = self._advance(t, th)
            steps = np.zeros(t.size + 1, dtype=np.int64)
            np.add.at(steps, interval + 1, np.where(kept, sign, 0))
            # interval i ends at sample i (interval 0 starts at the previous call's
            # last sample, or is empty on the first call)
            out = start + np.cumsum(steps[1:])
        if out.size:
            self._last_count = int(out[-1])
        return out.astype(np.int64)

    def increments(self, shaft_angle_rad, t_s=None) -> np.ndarray:
        """Counts gained since the previous sample (continuing across calls)."""
        previous = self._last_count
        return count_increments(self.counts(shaft_angle_rad, t_s), previous)

    def _current_count(self, first_angle) -> int:
        if self._last_disc is None:
            return int(self._raw(self.disc_angle(first_angle))[0]) - self.zero_edge - self._missed
        return int(self._raw(np.array([self._last_disc]))[0]) - self.zero_edge - self._missed

    # -- edges -----------------------------------------------------------------------
    def edges(self, t_s, shaft_angle_rad) -> tuple[np.ndarray, np.ndarray]:
        """Time-stamped edges between samples of a shaft angle.

        Edge times are found by linear interpolation of the disc angle between samples
        (sample faster than the edges change rate: at 20 kHz and 1000 rad/s^2 the
        interpolation error is below 1 ns), edges lost above the count rate are dropped,
        and each kept edge is stamped with the capture clock's tick count.

        Parameters
        ----------
        t_s : array (N,)
            Sample times (s) from the capture clock's zero, increasing across calls.
        shaft_angle_rad : array (N,)

        Returns
        -------
        edge_times_s : array (M,)
            Captured time stamps, multiples of ``1 / capture_clock_hz``.
        edge_counts : array (M,) of int64
            The cumulative count just after each edge.
        """
        t = _as_1d(t_s, "t_s")
        th = _as_1d(shaft_angle_rad, "shaft_angle_rad")
        if t.shape != th.shape:
            raise ValueError(f"t_s and shaft_angle_rad differ in shape: {t.shape}, {th.shape}")
        start = self._current_count(th[:1])
        edge_t, sign, kept, _ = self._advance(t, th)
        counts = start + np.cumsum(np.where(kept, sign, 0))
        f = self.params.capture_clock_hz
        captured = np.floor(edge_t[kept] * f) / f
        return captured, counts[kept].astype(np.int64)

    def _advance(self, t, th):
        """All edge crossings since the last sample; updates the stream state.

        Returns edge times, signs (+1 up, -1 down), a kept mask (not lost to the count
        rate) and the index of the sample each edge precedes.
        """
        if t.size == 0:
            return (np.empty(0), np.empty(0, np.int64), np.empty(0, bool), np.empty(0, np.int64))
        if np.any(np.diff(t) <= 0) or (self._last_t is not None and t[0] <= self._last_t):
            raise ValueError("encoder sample times must be strictly increasing across calls")
        disc = self.disc_angle(th)
        if self._last_t is None:
            tt, dd = t, disc
            first_interval = 0
        else:
            tt = np.concatenate([[self._last_t], t])
            dd = np.concatenate([[self._last_disc], disc])
            first_interval = -1
        raw = self._raw(dd)
        d = np.diff(raw)
        n = np.abs(d)
        total = int(n.sum())
        interval = np.repeat(np.arange(d.size), n)
        offset = np.arange(total) - np.repeat(np.cumsum(n) - n, n)
        sign = np.sign(d)[interval]
        # up: edges raw_i + 1 ... raw_{i+1}; down: edges raw_i ... raw_{i+1} + 1
        j = np.where(sign > 0, raw[interval] + offset + 1, raw[interval] - offset)
        frac = (self.edge_angle(j) - dd[interval]) / (dd[interval + 1] - dd[interval])
        edge_t = tt[interval] + np.clip(frac, 0.0, 1.0) * (tt[interval + 1] - tt[interval])
        gaps = np.diff(edge_t, prepend=self._last_edge_t)
        kept = gaps >= 1.0 / self.params.max_count_rate_hz
        self._missed += int(np.sum(sign[~kept]))
        if total:
            self._last_edge_t = float(edge_t[-1])
        self._last_t, self._last_disc = float(t[-1]), float(disc[-1])
        # index of the sample each edge comes before, in this call's numbering
        sample = interval + 1 + first_interval
        return edge_t, sign.astype(np.int64), kept, sample


class WheelEncoder:
    """An encoder on a drive motor: ``motor angle = gear_ratio * wheel angle``.

    Parameters
    ----------
    params : EncoderParams
    gear_ratio : float
        Reduction n between motor and wheel (Eq. 1).
    rng : numpy.random.Generator
    """

    def __init__(self, params: EncoderParams, gear_ratio: float, rng: np.random.Generator):
        if not gear_ratio > 0:
            raise ValueError(f"gear_ratio must be positive, got {gear_ratio}")
        self.gear_ratio = float(gear_ratio)
        self.encoder = IncrementalEncoder(params, rng)

    @property
    def params(self) -> EncoderParams:
        return self.encoder.params

    def measure(self, wheel_angle_rad, t_s=None) -> np.ndarray:
        """Cumulative ticks for wheel angles (rad); see :meth:`IncrementalEncoder.counts`."""
        return self.encoder.counts(self.gear_ratio * np.asarray(wheel_angle_rad, float), t_s)

    def increments(self, wheel_angle_rad, t_s=None) -> np.ndarray:
        """Ticks gained per sample (continuing across calls)."""
        return self.encoder.increments(self.gear_ratio * np.asarray(wheel_angle_rad, float), t_s)


def _as_1d(x, name: str) -> np.ndarray:
    a = np.atleast_1d(np.asarray(x, dtype=float))
    if a.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite")
    return a
