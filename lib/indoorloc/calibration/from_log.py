"""Calibrate a log from its own data: what ``indoorloc calibrate LOG`` estimates.

The thesis calibrates before it localizes (Sec. 4.2-4.3): the gyro's bias while the
robot stands still, the wheelbase factor epsilon (Eq. 8) from turns read off a
protractor. A log that arrives without a ``[calibration]`` table still holds what those
procedures need, if less directly: it stands still between moves, it turns, and where
it has absolute sightings (a beacon's fixes) they measure the turns and the distances
the wheels claim. :func:`calibrate_log` estimates, each with a 1-sigma uncertainty:

``gyro_bias_rad_s``
    the gyro's mean over every still stretch (Sec. 4.3, :func:`.gyro.bias_from_stationary`);
    its uncertainty from the scatter of the per-stop means, which also holds any
    wander of the bias, reported as ``gyro_bias_spread_rad_s``;
``gyro_scale``
    against the beacon's heading: each move between two stops is a turn through an
    angle the beacon measured at both stops (Eq. 10's ``S + B_s``,
    :func:`.gyro.scale_from_turns`). Without absolute headings the gyro is the reference
    and keeps its stated scale;
``epsilon``, ``c_left``, ``c_right``
    the wheels' turn of each move against the gyro's (Eq. 2, 8): the turn is
    ``(c_R d_R - c_L d_L) / (D epsilon)``, with ``c_L, c_R = c (1 -+ delta)``, a linear fit
    in ``(d_R - d_L) / D`` and ``(d_R + d_L) / D`` that gives ``epsilon / c`` and the wheel
    difference ``delta`` (UMBmark's ``E_d``); the distance scale ``c`` from the beacon's
    stop positions, whose distances the wheels (with the gyro's heading) state ``1 / c``
    times. Without a beacon ``c = 1``; without a gyro, none of the three;
``beacon_mount_theta_rad``
    a Northstar-type beacon's mounting yaw (:func:`.mount.calibrate_mount_yaw`); a beacon
    whose fixes carry the marker in the sensor's frame gets its whole mount and clock
    offset instead (:func:`.mount.calibrate_mount`: ``beacon_mount_*``,
    ``beacon_latency_s``);
``command_*``
    commanded velocities (``[source] odometry_is_commands``) with landmark sightings:
    their delay and scales (:func:`.commands.calibrate_commands`), printed only: the
    recommended estimator (:func:`self_calibration`) and ``indoorloc report`` apply them
    to the commands themselves.

Why the wheels are fitted against the gyro and not the other way: the two only give the
ratio of their scales, and a wheelbase is uncertain by per cent (the tyres' contact)
where a rate gyro's scale is good to a few tenths of one; a gyro scaled to wrong wheels
would spoil every gyro-aided method.

:meth:`LogCalibration.to_meta` writes the estimates into ``meta.toml``: the keys the
estimators read (``[calibration]``, :class:`~indoorloc.fusion.odometry.Calibration`;
a mount the log does not state, in ``[sensors.beacon.mount]``), and every estimate
with its uncertainty and how it was found in ``[calibration_estimates]``.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numpy as np

from ..fusion.ekf import EKFParams
from ..fusion.odometry import Calibration, MotionSource
from ..geometry import wrap_angle
from ..logs import Log
from ..logs.sensors import sensor_mount, sensors_for
from ..robot import PIONEER_3DX
from .commands import calibrate_commands
from .gyro import bias_from_stationary, scale_from_turns, stationary_mask
from .mount import MARKER_COLUMNS, calibrate_mount, calibrate_mount_yaw

__all__ = [
    "STILL_SPEED_M_S",
    "Estimate",
    "LogCalibration",
    "Stops",
    "calibrate_log",
    "calibrated_meta",
    "gyro_bias_at_rest",
    "mount_unstated",
    "self_calibration",
    "still_stops",
    "wheel_travel",
]

STILL_SPEED_M_S = 0.002
"""Wheel speed below which the robot counts as standing still: far below any driven
speed, above the encoder jitter of a parked robot in the physics engine."""
MIN_STOP_S = 1.0
"""Shortest still stretch that counts as a stop (its gyro mean and its beacon fixes)."""
MIN_STOP_FIXES = 5
"""Fewest beacon fixes in a stop for its heading and position to be used."""
STOP_HEADING_WINDOW_RAD = math.radians(45.0)
"""A stop's heading is the circular mean of its fixes within this of their first mean:
Northstar's heading flips sign far from the projector (thesis Sec. 4.7.2)."""
MIN_STOP_AGREEMENT = 0.8
"""Share of a stop's fixes that must lie in that window for its heading to be used."""
BEACON_SCALE_TOLERANCE = 0.01
"""How far a beacon's own distances may be scaled (1 %): the log cannot show it, so it is
added to the distance scale's uncertainty. In the simulated lab, Northstar's distances
between stops within 1.8 m of the projector are 0.6-0.9 % short of the truth (its
projector's tilt and the ceiling's height)."""
GYRO_SCALE_TOLERANCE = 0.01
"""A rate gyro's scale-factor tolerance (1 %; the simulated gyro's drifts by 0.5 %): an
estimate less certain than this is reported, not written."""
MIN_TURN_RAD = math.radians(20.0)
"""Smallest turn of a move that measures the gyro's scale against the beacon's heading
(whose stop means err by a degree or more)."""
MIN_BASELINE_M = 0.5
"""Shortest distance between two stops that measures the distance scale."""
MAX_PAIR_HEADING_ERR_RAD = math.radians(0.5)
"""Most heading uncertainty the gyro may gather between two stops that measure the
distance scale: the wheels' distance between them then follows from their travel."""


@dataclass(frozen=True)
class Estimate:
    """One calibration value with its 1-sigma uncertainty."""

    value: float
    std: float
    unit: str
    how: str
    """How it was found (one line)."""


@dataclass
class LogCalibration:
    """What :func:`calibrate_log` found: estimates by name, and what it could not find."""

    estimates: dict[str, Estimate] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    """Each quantity that could not be estimated from the log, and why."""
    mount_stated: bool = True
    """Whether the log states its beacon's mount (then an estimate is not written)."""

    def calibration(self, base: Calibration | None = None) -> Calibration:
        """The ``[calibration]`` table: these estimates over ``base`` (the log's own)."""
        values = (base or Calibration()).to_meta()
        for key in values:
            if key in self.estimates:
                values[key] = self.estimates[key].value
        return Calibration(**values)

    def to_meta(self, meta: dict) -> dict:
        """A copy of ``meta`` with the estimates written (see the module docstring)."""
        out = copy.deepcopy(meta)
        out["calibration"] = self.calibration(Calibration.from_meta(meta)).to_meta()
        mount = {
            k: self.estimates[f"beacon_mount_{k}"].value
            for k in ("x_m", "y_m", "theta_rad")
            if f"beacon_mount_{k}" in self.estimates
        }
        if mount and not self.mount_stated:
            sensor = _beacon_sensor(meta)
            stated = dict(
                zip(("x_m", "y_m", "theta_rad"), sensor_mount(meta, "beacon"), strict=True)
            )
            table = out.setdefault("sensors", {}).setdefault(sensor, {})
            table["mount"] = {**stated, **mount}
            latency = self.estimates.get("beacon_latency_s")
            if latency is not None and latency.value > 0:  # a fix taken before its stamp
                table.setdefault("params", {})["latency_s"] = latency.value
        out["calibration_estimates"] = {
            name: {"value": e.value, "std": e.std, "unit": e.unit, "how": e.how}
            for name, e in self.estimates.items()
        }
        return out

    def lines(self) -> list[str]:
        """One printable line per estimate, then the notes."""
        out = []
        for name, e in self.estimates.items():
            out.append(f"{name:28s} {e.value:12.6g} +- {e.std:<10.2g} {e.unit:8s} {e.how}")
        return out + [f"not estimated: {note}" for note in self.notes]


def _beacon_sensor(meta: dict) -> str:
    """The ``[sensors.<name>]`` the beacon stream's mount is read from (``beacon`` if none)."""
    return next((n for n, spec in sensors_for(meta, "beacon") if "mount" in spec), "beacon")


# ------------------------------------------------------------------ motion and stops
def wheel_travel(log: Log) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nominal travel of each wheel per motion message: ``(t_s, du_left_m, du_right_m)``.

    Read through :class:`~indoorloc.fusion.odometry.MotionSource` (the estimators' own
    reading of ``wheels`` or ``odometry``) with no calibration applied. Row ``k`` is the
    travel over the interval ending at ``t_s[k]``; the first row has none.
    """
    stream = "wheels" if log.wheels is not None else "odometry"
    frame = log.streams.get(stream)
    if frame is None or len(frame) < 2:
        raise ValueError(f"{_where(log)}: needs wheels.csv or odometry.csv to calibrate")
    # a log that names no robot is read as the estimators read it (fusion.make)
    source = MotionSource(log.robot or PIONEER_3DX, available=frozenset({stream}))
    t = frame["t"].to_numpy(dtype=float)
    source.reset(float(t[0]))
    read = source.wheels if stream == "wheels" else source.odometry
    du = np.zeros((len(t), 2))
    for k, row in enumerate(frame.to_dict("records")):
        step = read(float(t[k]), row)
        if step is not None:
            du[k] = step[1:]
    return t, du[:, 0], du[:, 1]


@dataclass(frozen=True)
class Stops:
    """The still stretches of a log, found from its wheels, as gyro sample ranges."""

    still: np.ndarray
    """Per gyro sample: the robot stands still (bool)."""
    start: np.ndarray
    """First gyro index of each stop."""
    end: np.ndarray
    """Last gyro index of each stop (inclusive)."""


def still_stops(log: Log, margin_s: float = 0.5, min_s: float = MIN_STOP_S) -> Stops:
    """Gyro samples at which no wheel turns within ``margin_s`` (:func:`.gyro.stationary_mask`),
    grouped into stops of at least ``min_s``.

    A wheel turns in an interval when its travel over it exceeds :data:`STILL_SPEED_M_S`
    times its length, and both ends of such an interval count as moving; so does the
    first motion sample, which ends no interval.
    """
    if log.gyro is None or len(log.gyro) < 2:
        raise ValueError(f"{_where(log)}: needs gyro.csv to find the gyro bias at rest")
    t_m, du_l, du_r = wheel_travel(log)
    dt = np.diff(t_m)
    if np.any(dt <= 0):
        raise ValueError(f"{_where(log)}: motion time stamps must increase")
    speed = np.maximum(np.abs(du_l[1:]), np.abs(du_r[1:])) / dt
    turning = speed > STILL_SPEED_M_S  # over the interval from sample k to k + 1
    # the wheels turned somewhere inside that interval: both its ends count as moving
    moving = np.concatenate([[True], turning]) | np.concatenate([turning, [False]])
    t_g = log.gyro["t"].to_numpy(dtype=float)
    still = stationary_mask(t_g, t_m, moving, margin_s)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], still.astype(int), [0]])))
    start, end = edges[::2], edges[1::2] - 1
    long = t_g[end] - t_g[start] >= min_s
    return Stops(still, start[long], end[long])


def gyro_bias_at_rest(log: Log, stops: Stops | None = None):
    """The gyro's mean over every still sample (thesis Sec. 4.3).

    Returns the :class:`~.gyro.BiasEstimate`, the standard deviation of the per-stop
    means (NaN with fewer than three stops) and the number of stops.
    """
    stops = stops or still_stops(log)
    g = log.gyro
    if stops.still.sum() < 2:
        raise ValueError(f"{_where(log)}: no stationary stretch to measure the gyro bias on")
    w = g["omega_z"].to_numpy(dtype=float)
    est = bias_from_stationary(g["t"].to_numpy(dtype=float)[stops.still], w[stops.still])
    means = np.array([w[a : b + 1].mean() for a, b in zip(stops.start, stops.end, strict=True)])
    spread = float(means.std(ddof=1)) if means.size >= 3 else math.nan
    return est, spread, means.size


# ------------------------------------------------------------------ the estimates
def _where(log: Log) -> str:
    return str(log.path) if log.path is not None else "log"


def _robust_keep(residual: np.ndarray) -> np.ndarray:
    """Rows within 3 robust sigmas (1.4826 MAD) of zero: a flipped heading, a bumped wheel."""
    sigma = 1.4826 * float(np.median(np.abs(residual)))
    return np.abs(residual) <= 3.0 * max(sigma, 1e-12)


def _stop_sightings(log: Log, t_g: np.ndarray, stops: Stops):
    """Per stop: the beacon's circular-mean heading and median position, or NaN."""
    b = log.beacon
    n = len(stops.start)
    heading, xy = np.full(n, np.nan), np.full((n, 2), np.nan)
    if b is None or "theta" not in b or not len(b):
        return heading, xy
    tb = b["t"].to_numpy(dtype=float)
    th = b["theta"].to_numpy(dtype=float)
    pos = b[["x", "y"]].to_numpy(dtype=float)
    lo = np.searchsorted(tb, t_g[stops.start], side="left")
    hi = np.searchsorted(tb, t_g[stops.end], side="right")
    for k in range(n):
        if hi[k] - lo[k] < MIN_STOP_FIXES:
            continue
        z = np.exp(1j * th[lo[k] : hi[k]])
        mean = np.angle(z.mean())
        near = np.abs(np.angle(z * np.exp(-1j * mean))) <= STOP_HEADING_WINDOW_RAD
        if near.mean() < MIN_STOP_AGREEMENT:
            continue
        heading[k] = float(np.angle(z[near].mean()))
        xy[k] = np.median(pos[lo[k] : hi[k]], axis=0)
    return heading, xy


def _gyro_scale(raw_turn, duration, beacon_turn, bias):
    """Eq. 10's scale from the moves that turn, against the beacon's heading change.

    A move's beacon turn is unwrapped near the gyro's (the beacon measures heading modulo
    2 pi); moves beyond 3 robust sigmas of the fit are dropped (a stop's heading read
    off a flipped fix). None when fewer than three turning moves remain.
    """
    i, T = raw_turn, duration
    gyro_turn = i - bias * T
    ref = gyro_turn + wrap_angle(beacon_turn - gyro_turn)
    use = np.isfinite(ref) & (np.abs(gyro_turn) > MIN_TURN_RAD)
    if use.sum() < 3:
        return None
    i, T, ref = i[use], T[use], ref[use]
    first = scale_from_turns(i, T, ref, bias)
    keep = _robust_keep((i - bias * T) / ref - first.scale)
    if keep.sum() < 3:
        return None
    return scale_from_turns(i[keep], T[keep], ref[keep], bias)


def _wheel_turn_fit(true_turn, d_left, d_right, wheelbase_m):
    """``true_turn = a1 (d_R - d_L) / D + a2 (d_R + d_L) / D``: (a1, a2) and their covariance."""
    A = np.column_stack([d_right - d_left, d_right + d_left]) / wheelbase_m
    keep = np.ones(len(true_turn), dtype=bool)
    for _ in range(3):
        coef, *_ = np.linalg.lstsq(A[keep], true_turn[keep], rcond=None)
        keep = _robust_keep(true_turn - A @ coef)
    coef, *_ = np.linalg.lstsq(A[keep], true_turn[keep], rcond=None)
    res = true_turn[keep] - A[keep] @ coef
    dof = max(int(keep.sum()) - 2, 1)
    cov = float(res @ res) / dof * np.linalg.inv(A[keep].T @ A[keep])
    return coef, cov


def _distance_scale(base_xy, sigma_m, odo_xy, heading_err_rad, max_blocks: int = 10):
    """``c``: beacon distances between stops over the wheels' (with the gyro's heading).

    Over pairs of stops at least :data:`MIN_BASELINE_M` apart whose gyro heading may have
    erred by at most :data:`MAX_PAIR_HEADING_ERR_RAD` between them (``heading_err_rad``:
    the accumulated heading uncertainty at each stop), so that an error in the turns
    cannot change the distance, ``|b_l - b_k| = c |o_l - o_k|`` by weighted least squares,
    each pair weighed by ``1 / (s_k^2 + s_l^2)`` with ``s`` the beacon's position std at
    the stop (it grows away from the projector, :class:`~indoorloc.fusion.ekf.BeaconNoise`);
    pairs beyond 3 robust sigmas are dropped.
    The uncertainty is a delete-a-block jackknife over time (up to ``max_blocks`` blocks
    of stops): a beacon's errors at nearby stops are shared, so the pairs are not
    independent.
    """
    n = len(base_xy)
    ok = np.flatnonzero(np.isfinite(base_xy).all(axis=1))
    if len(ok) < 2:
        return None
    k, m = (v.ravel() for v in np.meshgrid(ok, ok, indexing="ij"))
    k, m = k[k < m], m[k < m]
    d = np.hypot(*(base_xy[m] - base_xy[k]).T)
    u = np.hypot(*(odo_xy[m] - odo_xy[k]).T)
    w = 1.0 / (sigma_m[k] ** 2 + sigma_m[m] ** 2)
    drift = heading_err_rad[m] - heading_err_rad[k]
    use = (u >= MIN_BASELINE_M) & (drift <= MAX_PAIR_HEADING_ERR_RAD)
    k, m, d, u, w = k[use], m[use], d[use], u[use], w[use]
    n_blocks = min(max_blocks, len(ok) // 2)
    if n_blocks < 3 or len(d) < 2 * n_blocks:
        return None
    c0 = float((w * d) @ u / ((w * u) @ u))
    keep = _robust_keep((d - c0 * u) * np.sqrt(w))
    k, m, d, u, w = k[keep], m[keep], d[keep], u[keep], w[keep]
    c = float((w * d) @ u / ((w * u) @ u))
    block_k = np.minimum(k * n_blocks // n, n_blocks - 1)
    block_m = np.minimum(m * n_blocks // n, n_blocks - 1)
    jack = []
    for j in range(n_blocks):
        out = (block_k != j) & (block_m != j)
        if out.sum() >= 2:
            jack.append(float((w[out] * d[out]) @ u[out] / ((w[out] * u[out]) @ u[out])))
    jack = np.array(jack)
    std = math.sqrt((len(jack) - 1) / len(jack) * float(((jack - jack.mean()) ** 2).sum()))
    return c, std, len(d)


def _track_at(t_g, heading, t_m, du_l, du_r, delta):
    """Dead-reckoned (x, y) at the gyro's times: wheel travel on the gyro's heading."""
    travel = 0.5 * ((1.0 - delta) * du_l + (1.0 + delta) * du_r)
    th = np.interp(t_m, t_g, heading)
    mid = np.concatenate([[th[0]], 0.5 * (th[1:] + th[:-1])])
    x = np.cumsum(travel * np.cos(mid))
    y = np.cumsum(travel * np.sin(mid))
    return np.column_stack([np.interp(t_g, t_m, x), np.interp(t_g, t_m, y)])


def calibrate_log(log: Log, mount: bool = True) -> LogCalibration:
    """Estimate from ``log`` what it can of its calibration (module docstring).

    ``mount=False`` skips the beacon's mount (it runs a filter over the whole log).
    Raises ValueError, naming the log, when it has no motion stream.
    """
    out = LogCalibration()
    src = log.meta.get("source", {})
    _commands(log, src, out)
    if log.robot is None:
        out.notes.append("gyro bias, gyro scale, wheel turn: meta.toml states no [robot]")
    elif log.gyro is None:
        out.notes.append("gyro bias, gyro scale, wheel turn: the log has no gyro.csv")
        wheel_travel(log)  # still checks the motion stream
    else:
        stops = still_stops(log)
        est, spread, n_stops = gyro_bias_at_rest(log, stops)
        std = spread / math.sqrt(n_stops) if n_stops >= 3 else est.std_rad_s
        bias = out.estimates["gyro_bias_rad_s"] = Estimate(
            est.bias_rad_s,
            max(std, est.std_rad_s),
            "rad/s",
            f"mean at rest, {est.n} samples in {n_stops} stops",
        )
        if n_stops >= 3:
            out.estimates["gyro_bias_spread_rad_s"] = Estimate(
                spread, spread / math.sqrt(2 * (n_stops - 1)), "rad/s", "std of the per-stop means"
            )
        _turns(log, stops, bias, out)
    if mount:
        _mount(log, src, out)
    return out


def _commands(log: Log, src: dict, out: LogCalibration) -> None:
    if not (src.get("odometry_is_commands") and log.landmark_obs is not None):
        return
    cal = calibrate_commands(log)
    how = (
        f"landmark sightings, {cal.pairs} pairs (not written: the recommended estimator "
        "and indoorloc report apply it themselves)"
    )
    out.estimates["command_delay_s"] = Estimate(cal.delay_s, cal.delay_std_s, "s", how)
    out.estimates["command_v_scale"] = Estimate(cal.v_scale, cal.v_scale_std, "", how)
    out.estimates["command_omega_scale"] = Estimate(cal.omega_scale, cal.omega_scale_std, "", how)


def _turns(log: Log, stops: Stops, bias: Estimate, out: LogCalibration) -> None:
    """Gyro scale (beacon), wheel turn (gyro) and distance scale (beacon) over the moves."""
    g = log.gyro
    t_g = g["t"].to_numpy(dtype=float)
    w = g["omega_z"].to_numpy(dtype=float)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(t_g))])
    a, b = stops.end[:-1], stops.start[1:]  # each move: from one stop's end to the next's start
    if len(a) < 3:
        out.notes.append("gyro scale, wheel turn: fewer than three moves between stops")
        return
    raw_turn, duration = cum[b] - cum[a], t_g[b] - t_g[a]
    heading_b, stop_xy = _stop_sightings(log, t_g, stops)
    k_g, k_unc = _gyro_scale_estimate(log, raw_turn, duration, np.diff(heading_b), bias, out)
    true_turn = (raw_turn - bias.value * duration) / k_g

    t_m, du_l, du_r = wheel_travel(log)
    cum_l, cum_r = np.cumsum(du_l), np.cumsum(du_r)
    d_l = np.interp(t_g[b], t_m, cum_l) - np.interp(t_g[a], t_m, cum_l)
    d_r = np.interp(t_g[b], t_m, cum_r) - np.interp(t_g[a], t_m, cum_r)
    (a1, a2), cov = _wheel_turn_fit(true_turn, d_l, d_r, log.robot.wheelbase_m)
    eps_c, delta = 1.0 / a1, a2 / a1
    # a bias error turns every move alike, which the fit's residuals cannot show: carried
    # through by refitting with the bias one sigma off
    (b1, b2), _ = _wheel_turn_fit(
        true_turn - bias.std * duration / k_g, d_l, d_r, log.robot.wheelbase_m
    )
    eps_c_rel = math.hypot(math.sqrt(cov[0, 0]) / a1, k_unc / k_g, b1 / a1 - 1.0)
    delta_std = math.hypot(math.sqrt(cov[1, 1]) / abs(a1), b2 / b1 - delta)

    # each move's heading may err by its turn times the scale's uncertainty and by the
    # bias's uncertainty over its length
    step_err = np.abs(true_turn) * k_unc / k_g + bias.std * duration
    heading_err = np.concatenate([[0.0], np.cumsum(step_err)])
    heading = (cum - bias.value * (t_g - t_g[0])) / k_g
    odo_xy = _track_at(t_g, heading, t_m, du_l, du_r, delta)[(stops.start + stops.end) // 2]
    noise = EKFParams().beacon
    sigma = np.array([noise.std(x, y)[0] for x, y in stop_xy])
    base_xy = _base_positions(log, stop_xy, heading_b)
    dist = _distance_scale(base_xy, sigma, odo_xy, heading_err)
    moves = f"wheel turn against the gyro's over {len(a)} moves"
    if dist is None:
        c, c_std, how = 1.0, 0.0, f"{moves} (distance scale 1)"
        out.notes.append(
            f"distance scale: no beacon positions at stops {MIN_BASELINE_M} m apart "
            "on a straight enough path"
        )
    else:
        c, c_fit_std, n_pairs = dist
        c_std = math.hypot(c_fit_std, BEACON_SCALE_TOLERANCE * c)
        how = f"{moves}, times the distance scale"
        for side, sign in (("c_left", -1.0), ("c_right", 1.0)):
            out.estimates[side] = Estimate(
                c * (1.0 + sign * delta),
                math.hypot(c_std, c * delta_std),
                "",
                f"beacon distances between stops, {n_pairs} pairs; wheel difference "
                f"{delta:+.2e} +- {delta_std:.1e} from the turns",
            )
    out.estimates["epsilon"] = Estimate(
        eps_c * c, eps_c * c * math.hypot(eps_c_rel, c_std / c), "", how
    )


def _gyro_scale_estimate(log, raw_turn, duration, beacon_turn, bias, out) -> tuple[float, float]:
    """The gyro scale to use and its uncertainty; recorded in ``out`` when measured."""
    scale = _gyro_scale(raw_turn, duration, beacon_turn, bias.value)
    stated = Calibration.from_meta(log.meta).gyro_scale
    if scale is None:
        out.notes.append("gyro scale: no absolute heading at the stops around three turns")
    elif scale.std > GYRO_SCALE_TOLERANCE:
        out.notes.append(
            f"gyro scale: {scale.scale:.4f} +- {scale.std:.4f} over {scale.n_turns} turns is "
            f"less certain than a rate gyro's own (+-{GYRO_SCALE_TOLERANCE:.0%}); kept at "
            f"{stated:g}"
        )
    else:
        out.estimates["gyro_scale"] = Estimate(
            scale.scale, scale.std, "", f"against the beacon's heading over {scale.n_turns} turns"
        )
        return scale.scale, scale.std
    return stated, GYRO_SCALE_TOLERANCE * stated


def _base_positions(log: Log, stop_xy: np.ndarray, heading_b: np.ndarray) -> np.ndarray:
    """The base's position at each stop from the beacon's, through the stated mount."""
    mx, my, mt = sensor_mount(log.meta, "beacon")
    th = heading_b - mt
    c, s = np.cos(th), np.sin(th)
    return np.column_stack([stop_xy[:, 0] - c * mx + s * my, stop_xy[:, 1] - s * mx - c * my])


def _mount(log: Log, src: dict, out: LogCalibration) -> None:
    b = log.beacon
    if b is None or not len(b):
        out.notes.append("beacon mount: the log has no beacon.csv")
        return
    stated = any("mount" in spec for _, spec in sensors_for(log.meta, "beacon"))
    out.mount_stated = stated and src.get("beacon_mount_stated", True)
    if log.odometry is not None and all(c in b for c in MARKER_COLUMNS):
        m = calibrate_mount(log)
        how = f"marker sightings, {m.pairs} pairs (hand-eye fit)"
        for key, value, std, unit in (
            ("x_m", m.x_m, m.std[0], "m"),
            ("y_m", m.y_m, m.std[1], "m"),
            ("theta_rad", m.theta_rad, m.std[2], "rad"),
        ):
            out.estimates[f"beacon_mount_{key}"] = Estimate(value, std, unit, how)
        # the delay grid's step: the fit does not give a finer uncertainty
        out.estimates["beacon_latency_s"] = Estimate(m.delay_s, 0.02, "s", how)
    elif "theta" in b:
        yaw, sd = calibrate_mount_yaw(log)
        how = "beacon heading against a position-only filter's"
        if out.mount_stated:
            how += f" (stated {sensor_mount(log.meta, 'beacon')[2]:g}: kept)"
        out.estimates["beacon_mount_theta_rad"] = Estimate(yaw, sd, "rad", how)
        out.notes.append(
            "beacon clock offset: fixes in the room frame are compared at stops, where a "
            "delay does not show (a marker in the sensor's frame would give it)"
        )
    else:
        out.notes.append("beacon mount: fixes carry neither a heading nor a marker position")


# ------------------------------------------------------- for an estimator, online
def mount_unstated(log: Log) -> bool:
    """Whether the log's fix sensor has a mount to calibrate (not stated, marker columns)."""
    b = log.beacon
    stated = log.meta.get("source", {}).get("beacon_mount_stated", True)
    return b is not None and not stated and all(c in b for c in MARKER_COLUMNS)


def self_calibration(log: Log) -> dict:
    """What the recommended estimator takes from :func:`calibrate_log`'s steps, as tables.

    The estimator applies only what is safe to apply without a person looking at it: the
    gyro bias at rest; for commanded velocities with landmark sightings their delay and
    scales (as ``c_left = c_right = v_scale``, ``epsilon = v_scale / omega_scale`` and
    ``odometry_delay_s``, which the estimator applies online); and a fix sensor's mount
    where the log says it does not state one. Returns ``{"calibration": {...}, "mounts":
    {...}, "steps": {...}}``: a ``[calibration]`` table, estimated mounts by sensor, and
    what each step found, for a report.
    """
    cal: dict = {}
    steps: dict = {}
    mounts: dict = {}
    if log.gyro is not None and (log.odometry is not None or log.wheels is not None):
        try:
            est, _, n_stops = gyro_bias_at_rest(log)
        except ValueError:  # no stop long enough: the filter's bias state starts at 0
            pass
        else:
            cal["gyro_bias_rad_s"] = est.bias_rad_s
            steps["gyro_bias"] = {
                "std_rad_s": est.std_rad_s, "samples": int(est.n), "stops": int(n_stops)
            }  # fmt: skip
    src = log.meta.get("source", {})
    if src.get("odometry_is_commands") and log.landmark_obs is not None:
        c = calibrate_commands(log, jackknife=False)
        cal.update(
            c_left=c.v_scale,
            c_right=c.v_scale,
            epsilon=c.v_scale / c.omega_scale,
            odometry_delay_s=c.delay_s,
        )
        steps["commands"] = {
            "delay_s": c.delay_s, "v_scale": c.v_scale, "omega_scale": c.omega_scale,
            "pairs": c.pairs,
        }  # fmt: skip
    if mount_unstated(log):
        m = calibrate_mount(log)
        mounts["beacon"] = {"x_m": m.x_m, "y_m": m.y_m, "theta_rad": m.theta_rad}
        steps["mount"] = {**mounts["beacon"], "delay_s": m.delay_s, "pairs": m.pairs}
    return {"calibration": cal, "mounts": mounts, "steps": steps}


def calibrated_meta(meta: dict, result: dict) -> dict:
    """A copy of ``meta`` with :func:`self_calibration`'s result written in.

    Keys already in the log's ``[calibration]`` win (a stated calibration is not
    overwritten); estimated mounts replace the unstated ones.
    """
    out = copy.deepcopy(meta or {})
    out["calibration"] = {**result.get("calibration", {}), **out.get("calibration", {})}
    sensors = out.setdefault("sensors", {})
    for name, mount in result.get("mounts", {}).items():
        sensors.setdefault(name, {})["mount"] = dict(mount)
    return out
