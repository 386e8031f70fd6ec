"""The recommended estimator: one EKF, configured from what the log holds, watched by its NIS.

``indoorloc localize LOG --out est.csv`` runs this method (:data:`DEFAULT_METHOD`) when
no ``--method`` is given. Every choice below is made from the log's streams and its
``meta.toml``, never from its reference or from a score, so that a log nobody has seen
gets the same treatment as the book's:

1. **Calibration from the log** where ``[calibration]`` does not state it
   (:func:`~indoorloc.calibration.from_log.self_calibration`): gyro bias at standstill,
   the delay and scales of commanded velocities, an unstated fix-sensor mount. The
   delay is met online by holding each odometry message that long.
2. **State blocks the streams support** (:func:`choose_blocks`), on the EKF of
   :mod:`indoorloc.fusion.ekf` (pose and gyro bias always):

   ``odometry_scales`` + ``beacon_errors`` + ``beacon_geometry`` + ``fix_thinning``
       a beacon that gives full-pose fixes with no marker identity (Northstar): its
       slowly varying and constant errors as states, one fix per 5 cm of wheel travel
       (``ekf_coloured_thinned``); the errors of its frame that grow with distance from
       the projector (scale, heading gradient: the spots' heights) and the odometry's
       scales as states too. Successive fixes from one place share their error;
       taking them as independent made the plain ``ekf`` hundreds of times
       overconfident on simulated experiment 2. With ``beacon_errors`` alone the frame's
       offsets took up the wheels' size error (4.5 % on the simulated lab robot) and
       the frame's growing errors turned the heading: up to 1.2 % of distance at the
       end of experiment 2 over 8 seeds (NEES 13 on that seed); with all three, at most
       0.7 %.
   ``odometry_scales`` + ``range_scale`` (+ ``landmark_yaw`` for sightings, +
   ``fix_thinning`` for fiducial fixes)
       landmark sightings against a map, or fiducial fixes: the odometry's speed and
       turn scales and the landmark sensor's range scale as states (``ekf_scale``), with
       every absolute reading weighed as sharing its error with the next
       (``fix_var_factor`` 4, :data:`~indoorloc.fusion.ekf.SCALE_EKF_PARAMS`).
       Wheels are never calibrated perfectly and commands even less; the readings
       observe the scales, so the filter need not be told them. A sighting's bearing
       also carries the sensor's yaw about the mount the log states (a mount measured
       by hand, good to a few degrees): a state too (:data:`LANDMARK_EKF`). A mount
       stated 2 deg off its true yaw made every bearing err alike and the filter
       overconfident (NEES 10-11 on the held-out log; 3-4 with the state).
   none
       motion and gyro only: the EKF with its bias state.
   ``gyro_scale``, added to any of these
       a gyro whose log states its scale-factor spread (``scale_std``, and
       ``scale_corr_time_s``): the scale error as a Gauss-Markov state (Eq. 10-11) in
       place of the plain filter's heading noise per radian turned. A slowly drifting
       scale turns every turn of a run alike; the random walk per radian takes them as
       independent, and on simulated experiment 2 told the simulated gyro's true 0.5 %
       it left the heading overconfident (heading NEES up to 9.6 on a seed).
3. **Stated noise** (``[sensors.NAME.noise]``, keys with units) replaces the filter's
   defaults, as in every estimator (:func:`indoorloc.fusion.noise.resolve`).
4. **No silent failure** (:mod:`indoorloc.fusion.health`): each absolute stream's
   windowed NIS is checked against its chi-square bound; a failing window inflates the
   pose covariance (so the gate opens again on readings it had been rejecting); a run
   of gated-out beacon fixes resets the pose to the fix. Both mark the estimate's
   ``health`` column.

Why plain ``ekf`` and ``ekf_scale`` failed on the log that motivated this (issue 16):
``ekf`` weighed every one of many laser sightings per scan as independent (NEES 34),
and ``ekf_scale``, once off by more than its gate, rejected every sighting for 300 s
with no rule to bring it back (a landmark cannot reset a pose). The shared-error
weighting and the NIS monitor address those two mechanisms, not that log.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np

from ..logs import Log, Message
from ..logs.sensors import stated_noise
from .base import Estimator, register_method
from .ekf import (
    EKF,
    SCALE_EKF_PARAMS,
    THINNED_FIX_PARAMS,
    BeaconErrorParams,
    BeaconGeometryParams,
    EKFParams,
    GyroScaleParams,
    LandmarkYawParams,
    OdometryScaleParams,
    Preset,
    ScaleEKF,
)
from .health import HEALTH_CODES, HealthMonitor, HealthParams, inflate_pose
from .noise import resolve
from .params import fixed

__all__ = [
    "BLOCKS",
    "DEFAULT_METHOD",
    "BlockSettings",
    "Recommended",
    "RecommendedParams",
    "choose_blocks",
    "summary_lines",
]

DEFAULT_METHOD = "recommended"
"""The method ``indoorloc localize`` runs without ``--method``."""

NORTHSTAR_EKF = Preset(
    """``ekf_coloured_thinned`` with the odometry's scales and the beacon frame's
    growing errors as states: the recommended filter for Northstar-type fixes.""",
    params=THINNED_FIX_PARAMS,
    blocks=("odometry_scales", "beacon_error", "beacon_geometry"),
)
NORTHSTAR_EKF.name = "ekf_coloured_thinned+odometry_scales+beacon_geometry"  # not registered

NORTHSTAR_BLOCKS = ("odometry_scales", "beacon_errors", "beacon_geometry", "fix_thinning")

LANDMARK_EKF = Preset(
    """``ekf_scale`` with the landmark sensor's yaw about its stated mount as a state:
    the recommended filter for range-bearing sightings against a map.""",
    params=SCALE_EKF_PARAMS,
    blocks=("odometry_scales", "landmark_yaw"),
)
LANDMARK_EKF.name = "ekf_scale+landmark_yaw"  # not registered

BLOCKS = {
    NORTHSTAR_BLOCKS: (NORTHSTAR_EKF, THINNED_FIX_PARAMS),
    ("odometry_scales", "range_scale", "landmark_yaw"): (LANDMARK_EKF, SCALE_EKF_PARAMS),
    ("odometry_scales", "range_scale", "fix_thinning"): (
        ScaleEKF,
        replace(SCALE_EKF_PARAMS, min_fix_travel_m=THINNED_FIX_PARAMS.min_fix_travel_m),
    ),
    (): (
        Preset("The EKF with its bias state (motion and gyro only).", params=EKFParams()),
        EKFParams(),
    ),
}
"""State blocks (but ``gyro_scale``, which any of them may add) -> the preset of the EKF
that carries them and its settings."""
BLOCKS[()][0].name = "ekf"

GYRO_SCALE = "gyro_scale"
"""The block a gyro whose scale-factor spread is stated adds (:func:`choose_blocks`)."""

FIDUCIAL_COLUMNS = ("beacon_id",)
"""A beacon fix naming the marker it came from is a fiducial fix, not Northstar's."""


def choose_blocks(streams: dict, has_map: bool, meta: dict | None = None) -> tuple[str, ...]:
    """The state blocks for a log holding ``streams`` (name -> frame, or name -> columns).

    ``has_map``: the log has ``landmarks.csv`` for its ``landmark_obs``. ``meta``: with a
    gyro whose ``[sensors.NAME.noise] scale_std`` is stated, ``gyro_scale`` is added: a
    scale error that drifts slowly (Eq. 11) turns every turn alike, which a random walk
    per radian (the plain filter's ``gyro_scale_var_per_rad``) takes as independent.
    """
    beacon = streams.get("beacon")
    if beacon is not None and not any(c in beacon for c in FIDUCIAL_COLUMNS):
        blocks = NORTHSTAR_BLOCKS
    elif beacon is not None:
        blocks = ("odometry_scales", "range_scale", "fix_thinning")
    elif "landmark_obs" in streams and has_map:
        blocks = ("odometry_scales", "range_scale", "landmark_yaw")
    else:
        blocks = ()
    if "gyro" in streams and "scale_std" in stated_noise(meta, "gyro"):
        blocks = (*blocks, GYRO_SCALE)
    return blocks


@dataclass(frozen=True)
class BlockSettings:
    """The settings of every state block the recommended filter may carry (those its
    blocks use are read; ``--param white_frac=0.3``, ``--param gyro_scale.std=0.01``)."""

    odometry_scales: OdometryScaleParams = field(default_factory=OdometryScaleParams)
    landmark_yaw: LandmarkYawParams = field(default_factory=LandmarkYawParams)
    beacon_error: BeaconErrorParams = field(default_factory=BeaconErrorParams)
    beacon_geometry: BeaconGeometryParams = field(default_factory=BeaconGeometryParams)
    gyro_scale: GyroScaleParams = field(default_factory=GyroScaleParams)
    """Its ``std`` and ``time_constant_s`` are the gyro's stated ``scale_std`` and
    ``scale_corr_time_s`` where the log states them (a ``--param`` wins over both)."""


@dataclass(frozen=True)
class RecommendedParams:
    """Settings of :class:`Recommended` (``--param`` keys: these, the filter's and the
    blocks')."""

    filter: EKFParams | None = None
    """The EKF's settings; None: those of the chosen blocks (:data:`BLOCKS`) with the
    log's stated noise."""
    blocks: BlockSettings = field(default_factory=BlockSettings)
    health: HealthParams = field(default_factory=HealthParams)
    self_calibrate: bool = True
    """Calibrate from the log what its ``[calibration]`` does not state."""


@register_method(DEFAULT_METHOD)
class Recommended(Estimator):
    """The EKF with the state blocks the log's streams support, self-calibrated and
    NIS-monitored: the default of ``indoorloc localize`` (see the module docstring).

    Built from a log by :func:`~indoorloc.fusion.make` (``for_log``); built without one
    (live) it is the EKF with no extra blocks and the meta's calibration.
    """

    uses_landmark_map = True
    stream_order = EKF.stream_order

    def __init__(
        self,
        robot=None,
        meta=None,
        params: RecommendedParams | None = None,
        landmarks=None,
        blocks: tuple[str, ...] = (),
        calibration: dict | None = None,
    ):
        super().__init__(robot, meta)
        p = params or RecommendedParams()
        self.blocks = tuple(blocks)
        self.calibration_result = calibration
        """What :func:`~indoorloc.calibration.from_log.self_calibration` found (None: not run)."""
        if calibration is not None:
            from ..calibration.from_log import calibrated_meta

            self.meta = calibrated_meta(self.meta, calibration)
        preset, base = BLOCKS[tuple(b for b in self.blocks if b != GYRO_SCALE)]
        fp = p.filter or base  # the filter applies the log's stated noise (fusion.noise)
        names = list(preset.blocks)
        if GYRO_SCALE in self.blocks:  # the state carries what the per-radian noise spread
            names.append(GYRO_SCALE)
            fp = fixed(fp, gyro_scale_var_per_rad=0.0)
        settings = {n: getattr(p.blocks, n) for n in names}
        if GYRO_SCALE in settings:  # the gyro's stated scale error; --param over it
            settings[GYRO_SCALE] = resolve(self.meta, settings[GYRO_SCALE])
        self.params = replace(p, filter=fp)
        self.filter = EKF(self.robot, self.meta, fp, landmarks, blocks=tuple(settings.values()))
        self.filter.name = preset.name
        self.variant = preset.name + (f"+{GYRO_SCALE}" if GYRO_SCALE in settings else "")
        """The registered method whose blocks this configuration is (e.g. ``ekf_scale``),
        or the one it extends and the blocks it adds (:data:`NORTHSTAR_EKF`)."""
        self.delay_s = float(self.meta.get("calibration", {}).get("odometry_delay_s", 0.0))
        """Odometry messages are applied this long after their stamp (commands lead)."""
        self.monitor = HealthMonitor(self.params.health, self.filter._gates)
        self.late = self.filter.late
        self.rejected = self.filter.rejected

    @classmethod
    def for_log(cls, log: Log, params: RecommendedParams | None = None, landmarks=None):
        """The configuration for ``log``: blocks from its streams, calibration from itself."""
        p = params or RecommendedParams()
        cal = None
        if p.self_calibrate:
            from ..calibration.from_log import self_calibration

            cal = self_calibration(log)
        lm = log.landmarks if landmarks is None else landmarks
        blocks = choose_blocks(log.streams, lm is not None, log.meta)
        from .noise import with_sample_rates

        return cls(log.robot, with_sample_rates(log), p, lm, blocks, cal)

    # --- lifecycle --------------------------------------------------------------------
    def start(self, t_s: float, pose0, cov0=None) -> None:
        self.filter.start(t_s, pose0, cov0)
        self.t_s = float(t_s)
        self._pending: deque[Message] = deque()
        self._seen = 0
        self._resets = 0
        self._health = 0
        self.monitor = HealthMonitor(self.params.health, self.filter._gates)

    @property
    def pose(self) -> np.ndarray:
        return self.filter.pose

    @property
    def cov(self) -> np.ndarray:
        return self.filter.cov

    def estimate_row(self) -> tuple[float, ...]:
        return self.filter.estimate_row()

    def handles(self, stream: str) -> bool:
        # with odometry held back, every message releases what is due (as a live run would)
        return self.delay_s > 0.0 or self.filter.handles(stream)

    def process(self, msg: Message) -> bool:
        """Apply ``msg``; odometry waits :attr:`delay_s` (the commands' lead) first."""
        used = self._release(msg.t_s) if self._pending else False
        if self.delay_s > 0.0 and msg.stream == "odometry":
            self._pending.append(Message(msg.t_s + self.delay_s, msg.stream, msg.data))
            return used
        return self._apply(msg) or used

    def _release(self, t_s: float) -> bool:
        used = False
        while self._pending and self._pending[0].t_s <= t_s:
            used = self._apply(self._pending.popleft()) or used
        return used

    def run_stream(self) -> str | None:
        """The filter's (:meth:`EKF.run_stream`), unless odometry is held back."""
        return None if self.delay_s > 0.0 else self.filter.run_stream(self.streams_available)

    def runs(self, stream: str, data: dict):
        """:meth:`EKF.runs`, each run watched as :meth:`process` watches one message."""
        run = self.filter.runs(stream, data)
        t = data["t"]

        def watched(first: int, end: int, message) -> tuple:
            out = run(first, end, message)
            self._watch(float(t[end - 1]), stream)
            return out

        return watched

    def _apply(self, msg: Message) -> bool:
        used = self.filter.process(msg)
        self._watch(msg.t_s, msg.stream)
        return used

    def _watch(self, t_s: float, stream: str) -> None:
        """The health monitor's part, after the filter took messages up to ``t_s``."""
        f = self.filter
        self.t_s = f.t_s
        log = f.nis_log
        while self._seen < len(log):
            t, stream, nis, dof, _ = log[self._seen]
            self._seen += 1
            if stream == "gyro":
                continue  # the zero-rate update: a bias check, not a pose fix
            factor = self.monitor.add(t, stream, nis, dof)
            if factor is not None:
                f._set_P(inflate_pose(f.P, factor))
                self._health = max(self._health, 1)
        if f.resets > self._resets:
            self._resets = f.resets
            self.monitor.reset(t_s, stream)
            self._health = 2

    def take_health(self) -> str:
        """The worst health code (:data:`HEALTH_CODES`) since the last call."""
        code, self._health = HEALTH_CODES[self._health], 0
        return code

    # --- diagnostics --------------------------------------------------------------------
    @property
    def nis_log(self):
        return self.filter.nis_log

    def nis_frame(self):
        return self.filter.nis_frame()

    def describe(self) -> dict:
        """What was chosen and what happened: blocks, variant, calibration, health."""
        return {
            "method": self.name,
            "variant": self.variant,
            "blocks": list(self.blocks),
            "calibration": (self.calibration_result or {}).get("steps", {}),
            "health": self.monitor.counts(),
            "divergence_spans_s": [(a, b) for a, b, _ in self.monitor.spans()],
        }


def summary_lines(info: dict) -> list[str]:
    """:meth:`Recommended.describe` as lines for a person (``localize``, ``report``)."""
    lines = [f"filter: {info['variant']} (state blocks: {', '.join(info['blocks']) or 'none'})"]
    for step, found in info["calibration"].items():
        vals = (f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in found.items())
        lines.append(f"calibrated from the log: {step}: {', '.join(vals)}")
    if not info["health"]:
        lines.append("health: every window's NIS within its chi-square bound")
    for stream, acts in info["health"].items():
        lines.append(f"health: {stream}: " + ", ".join(f"{n} {a}" for a, n in acts.items()))
    for a, b in info["divergence_spans_s"]:
        lines.append(f"NIS above its bound at t = {a:.1f}-{b:.1f} s (rows marked in column health)")
    return lines
